import sys, numpy as np
sys.path.insert(0,'/tmp/qdiag')
from diag import run
from qorl.envs.cupfinder import decode
from qorl.exploration.boltzmann import boltzmann_probabilities as bp
alpha=float(sys.argv[1]); tau=float(sys.argv[2])
W=5000
far=[s for s in range(189) if decode(s)[2]<10 and decode(s)[0]==0]   # cup seen in upper 2 rows, front free
near=[s for s in range(189) if 10<=decode(s)[2]<20 and decode(s)[0]==0]
out={k:[] for k in ('pf','pfn','lockF','lockAll','gapTurn','turnVal','fwdVal','trueF')}
for ri in range(10):
    recs,snaps,log,agent=run(ri,alpha=alpha,tau=tau)
    steps=[e for e in log if e[0]=='S']; act=np.array([e[2] for e in steps])
    prev=[]; last=None
    for e in log:
        if e[0]=='R': last=e[1]
        else: prev.append(last); last=e[1]
    prev=np.array(prev)
    r={k:[] for k in out}
    for lo in range(0,30000,W):
        q=snaps[lo+W]; w=np.bincount(prev[lo:lo+W],minlength=189).astype(float)
        def pa(S): 
            ww=w[S]; P=np.array([bp(q[s],tau)[[0,4,5]].sum() for s in S]); return (ww*P).sum()/max(ww.sum(),1)
        r['pf'].append(pa(far)); r['pfn'].append(pa(near))
        gap=(q.max(1,keepdims=True)-q)/tau
        ww=w[far]; r['lockF'].append((ww*(gap[far,0]>10)).sum()/ww.sum()); r['lockAll'].append((ww*(gap[far][:,[0,4,5]]>10).all(1)).sum()/ww.sum())
        r['turnVal'].append((ww*q[far][:,[2,3]].max(1)).sum()/ww.sum()); r['fwdVal'].append((ww*q[far][:,[0,4,5]].max(1)).sum()/ww.sum())
        # actual fraction of approach actions taken in far states in the window
        m=np.isin(prev[lo:lo+W],far); r['trueF'].append(np.isin(act[lo:lo+W][m],[0,4,5]).mean())
        r['gapTurn'].append(0)
    for k in out: out[k].append(r[k])
print(f"alpha={alpha} tau={tau}: far-seen states (cup in image rows 0-1, front free), visit-weighted, 10 runs, per 5k window")
for k,lab in (('pf','p(F|LF|RF) far'),('trueF','taken F|LF|RF frac far'),('pfn','p(F|LF|RF) near rows2-3'),('lockF','F locked (gap>10tau) far'),('lockAll','F,LF,RF all locked far'),('turnVal','max Q(turn) far'),('fwdVal','max Q(F,LF,RF) far')):
    print(f"  {lab:26s}"," ".join(f"{x:6.3f}" for x in np.mean(out[k],0)))
