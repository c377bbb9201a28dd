import sys, numpy as np
from qorl.envs.cupfinder import decode
f=sys.argv[1]; tau=float(sys.argv[2]) if len(sys.argv)>2 else 0.02
d=np.load(f); Q=d['Q']; obs=d['obs']; act=d['act']; rew=d['rew']; prev=d['prev']; pose=d['pose']
# first experiences of (20, a)
for s in (20,83):
  for a in range(6):
    idx=np.where((prev==s)&(act==a))[0]
    print(f"s={s} a={a} n={len(idx)} first t={idx[:3].tolist()} rewards first={rew[idx[:3]].tolist()} frac bump={(rew[idx]<0).mean() if len(idx) else float('nan'):.2f}")
# locked (s,a): Q < -tau*10 relative to state's max while state visited often
print("t  visited_states  locked_pairs(Qmax-Q>10tau, state visited>=1)  frac of visits in states where ALL move actions(0,1,4,5) locked")
for k,t in enumerate(range(500,30001,500)):
    if t%5000: continue
    vis=np.bincount(prev[:t],minlength=189)
    q=Q[k]; gap=(q.max(1,keepdims=True)-q)/tau
    lk=(gap>10)&(vis[:,None]>0)
    allmove=(gap[:,[0,1,4,5]]>10).all(1)
    w=np.bincount(prev[t-5000:t],minlength=189)
    print(t,(vis>0).sum(),lk.sum(), f"{w[allmove].sum()/w.sum():.2f}", "n states all-move-locked:",allmove.sum())
# per episode: was cup ever seen, when spin started
ep_start=[0]+[i+1 for i in range(len(obs)) if False]
