import sys, numpy as np, collections
sys.path.insert(0,'/tmp/qdiag')
from diag import run
from qorl.envs.cupfinder import decode
alpha=float(sys.argv[1]); tau=float(sys.argv[2])
C=collections.Counter(); rows=[]
for ri in range(10):
    recs,snaps,log,agent=run(ri,alpha=alpha,tau=tau)
    steps=[e for e in log if e[0]=='S']; obs=np.array([e[1] for e in steps]); act=np.array([e[2] for e in steps]); pose=np.array([e[4] for e in steps]); rew=np.array([e[3] for e in steps])
    for r in recs:
        if not r.truncated or r.interactions<=15000: continue
        e=r.interactions-1; seg=slice(e-99,e+1)
        st=set(obs[seg].tolist())
        P=pose[seg]; bb=np.hypot(np.ptp(P[:,0]),np.ptp(P[:,1]))
        mix=np.bincount(act[seg],minlength=6)/100
        cells=sorted({decode(int(s))[2] for s in st}); fronts=sorted({decode(int(s))[0] for s in st})
        kind='unseen-spin' if (len(st)==1 and cells==[20]) else ('spin-in-place' if bb<0.05 else 'moving')
        C[kind]+=1
        if kind!='unseen-spin' and len(rows)<14:
            rows.append((ri,r.interactions,kind,len(st),round(bb,2),np.round(mix,2).tolist(),cells,fronts,int((rew[seg]<0).sum())))
print(f"alpha={alpha} tau={tau} late (>15k) truncated episodes by kind:",dict(C))
for x in rows: print("  run,t,kind,#obs,bbox_m,mix(F,B,L,R,LF,RF),cells,fronts,bumps:",x)
