import sys, numpy as np
from qorl.envs.cupfinder import decode
d=np.load(sys.argv[1]); obs=d['obs']; act=d['act']; rew=d['rew']; prev=d['prev']; pose=d['pose']
seen=np.array([decode(int(s))[2]!=20 for s in obs]); pseen=np.array([decode(int(s))[2]!=20 for s in prev])
# episode boundaries: prev at step i is reset obs when new episode; reconstruct from rewards/terminal: use step count 500 or +1
ends=[];n=0
for i in range(len(obs)):
    n+=1
    if rew[i]>0.5 or n==500: ends.append(i); n=0
starts=[0]+[e+1 for e in ends[:-1]]
print("times of last tries of move actions in state 20:",[int(np.where((prev==20)&(act==a))[0].max()) for a in (0,1,4,5)])
print("window  n  trunc  | trunc eps: seen-at-start  ever-seen  moved<5cm(whole ep) | succ eps mean len")
W=5000
for lo in range(0,30000,W):
    E=[(s,e) for s,e in zip(starts,ends) if lo<=e<lo+W]
    tr=[(s,e) for s,e in E if rew[e]<0.5]
    def f(s,e):
        P=pose[s:e+1]; return pseen[s], seen[s:e+1].any(), np.hypot(np.ptp(P[:,0]),np.ptp(P[:,1]))<0.05
    F=np.array([f(s,e) for s,e in tr]) if tr else np.zeros((0,3))
    sl=[e-s+1 for s,e in E if rew[e]>0.5]
    Fall=np.array([f(s,e) for s,e in E])
    print(f"{lo:5d} {len(E):3d} {len(tr)/len(E):.2f} | {F[:,0].mean() if len(F) else 0:.2f} {F[:,1].mean() if len(F) else 0:.2f} {F[:,2].mean() if len(F) else 0:.2f} | {np.mean(sl):.0f}  all-eps seen-at-start {Fall[:,0].mean():.2f}")
