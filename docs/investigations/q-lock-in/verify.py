import sys, numpy as np
sys.path.insert(0,'/tmp/qdiag')
from diag import run
from qorl.envs.cupfinder import decode
far=[s for s in range(189) if decode(s)[2]<10 and decode(s)[0]==0]
lastbump=[];nobump=[];tries_after=[];bumprate=[];d20=[];osc=[]
for ri in range(10):
    recs,snaps,log,agent=run(ri)
    steps=[e for e in log if e[0]=='S']; act=np.array([e[2] for e in steps]); rew=np.array([e[3] for e in steps]); obs=np.array([e[1] for e in steps])
    prev=[]; last=None
    for e in log:
        if e[0]=='R': last=e[1]
        else: prev.append(last); last=e[1]
    prev=np.array(prev)
    q=np.array(agent.q); gap=(q.max(1,keepdims=True)-q)/0.02
    for s in far:
        for a in (0,4,5):
            idx=np.where((prev==s)&(act==a))[0]
            if gap[s,a]>10 and len(idx):
                lastbump.append(rew[idx[-1]]<0)
                b=idx[rew[idx]<0]
                if len(b): tries_after.append(((idx>b[0])).sum())
                else: nobump.append((ri,s,a,len(idx),round(float(q[s,a]),3),round(float(q[s].max()),3)))
            if len(idx): bumprate.append((rew[idx]<0).mean())
    # Q(20,turn) before/after each unseen-spin truncated episode
    for r in recs:
        if r.truncated:
            t0=r.interactions-500; t1=r.interactions
            k0=(t0//500)*500; k1=(t1//500)*500
            if k0>=500 and k1 in snaps and k0 in snaps and len(set(obs[t1-100:t1]))==1 and obs[t1-1]==20:
                d20.append((snaps[k0][20,2:4].max(), snaps[k1][20,2:4].max()))
    v=np.array([snaps[t][20,2:4].max() for t in sorted(snaps)]); osc.append((v[10:].mean(), v[10:].std(), v[10:].min(), v[10:].max()))
lb=np.array(lastbump)
print(f"locked approach pairs (F/LF/RF, far-seen states) at 30k over 10 runs: {len(lb)}; last experience was a bump: {lb.mean():.2f}; tries after first bump: median {np.median(tries_after)}, mean {np.mean(tries_after):.2f}")
print(f"per-(s,a) bump rate of approach actions in far-seen states (pairs tried): mean {np.mean(bumprate):.3f}")
d=np.array(d20); print(f"unseen-spin truncated episodes: n={len(d)}; max Q(20,turn) before {d[:,0].mean():.3f} -> after {d[:,1].mean():.4f}")
o=np.array(osc); print("Q(20,turn) max over snapshots t>=5.5k per run: mean/std/min/max avg:",np.round(o.mean(0),3))
print('locked without any bump:',len(nobump),nobump[:8])
