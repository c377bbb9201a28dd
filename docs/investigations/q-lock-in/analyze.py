import sys, numpy as np
sys.path.insert(0,'/tmp/qdiag')
from diag import run
from qorl.envs.cupfinder import decode
from qorl.exploration.boltzmann import boltzmann_probabilities as bp
import argparse
p=argparse.ArgumentParser(); p.add_argument('--runs',default='0,4,9'); p.add_argument('--alpha',type=float,default=0.3); p.add_argument('--tau',type=float,default=0.02)
a=p.parse_args()
W=5000
agg={}
for ri in map(int,a.runs.split(',')):
    recs,snaps,log,agent=run(ri,alpha=a.alpha,tau=a.tau)
    steps=[e for e in log if e[0]=='S']
    obs=np.array([e[1] for e in steps]); act=np.array([e[2] for e in steps]); rew=np.array([e[3] for e in steps])
    prev=[]; last=None
    for e in log:
        if e[0]=='R': last=e[1]
        else: prev.append(last); last=e[1]
    prev=np.array(prev)
    pose=np.array([e[4] for e in steps])
    I=np.array([r.interactions for r in recs]); A=np.array([r.actions for r in recs]); T=np.array([r.truncated for r in recs])
    print(f"=== run {ri} alpha={a.alpha} tau={a.tau}")
    print(" window    ep_act trunc | H(pi)vis gap/tau>3 maxQ  Qmean(vis) | turn% unseen% | spin%trunc-ep")
    for lo in range(0,30000,W):
        m=(I>lo)&(I<=lo+W)
        Q=snaps[lo+W]
        vs=prev[lo:lo+W]; cnt=np.bincount(vs,minlength=189).astype(float); w=cnt/cnt.sum()
        H=np.array([-(lambda p:(p*np.log(np.maximum(p,1e-300))).sum())(bp(Q[s],a.tau)) for s in range(189)])
        srt=np.sort(Q,axis=1); gap=(srt[:,-1]-srt[:,-2])/a.tau
        ac=act[lo:lo+W]; turn=np.isin(ac,[2,3]).mean()
        unseen=np.mean([decode(int(s))[2]==20 for s in vs])
        print(f"{lo:5d}-{lo+W:5d} {A[m].mean():6.1f} {T[m].mean():.2f} | {(w*H).sum():.3f}/{np.log(6):.2f} {(w*(gap>3)).sum():.2f} {Q.max():.3f} {(w*Q.max(1)).sum():.3f} | {turn:.2f} {unseen:.2f}")
    # top visited states
    cnt=np.bincount(prev,minlength=189); top=np.argsort(-cnt)[:4]
    print(" top states (front,back,cell):",[(int(s),decode(int(s)),int(cnt[s])) for s in top])
    for s in top[:3]:
        print(f" state {s} {decode(int(s))}: Q over time (every 2500) and greedy action, p(greedy)")
        for t in range(2500,30001,2500):
            Q=snaps[t][s]; pr=bp(Q,a.tau)
            print(f"   t={t:5d} Q=" + " ".join(f"{x:+.3f}" for x in Q) + f"  greedy={Q.argmax()} p={pr.max():.2f}")
    # truncated episodes: what happens in last 200 steps
    ends=[i for i,e in enumerate(steps) if e[6]]
    if ends:
        acts=[];unseen=[];disp=[];nstates=[]
        for i in ends:
            seg=slice(i-199,i+1)
            acts.append(np.bincount(act[seg],minlength=6)/200)
            unseen.append(np.mean([decode(int(s))[2]==20 for s in obs[seg]]))
            P=pose[seg]; disp.append(np.hypot(P[:,0].max()-P[:,0].min(),P[:,1].max()-P[:,1].min()))
            nstates.append(len(set(obs[seg])))
        print(f" truncated eps: {len(ends)}; last 200 steps action mix F,B,L,R,LF,RF =",np.round(np.mean(acts,0),2),
              f"unseen frac {np.mean(unseen):.2f}; bbox diag of positions median {np.median(disp):.2f} m; distinct obs median {np.median(nstates)}")
        late=[i for i in ends if i>20000]; early=[i for i in ends if i<10000]
        for nm,L in (('early<10k',early),('late>20k',late)):
            if L:
                d=[];
                for i in L:
                    P=pose[i-199:i+1]; d.append(np.hypot(P[:,0].max()-P[:,0].min(),P[:,1].max()-P[:,1].min()))
                print(f"   {nm}: n={len(L)} bbox median {np.median(d):.2f} m, action mix",np.round(np.mean([np.bincount(act[i-199:i+1],minlength=6)/200 for i in L],0),2))
    np.savez(f'/tmp/qdiag/run{ri}_a{a.alpha}_t{a.tau}.npz', Q=np.array([snaps[t] for t in sorted(snaps)]), obs=obs, act=act, rew=rew, pose=pose, prev=prev)
