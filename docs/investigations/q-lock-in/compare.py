import sys, numpy as np
sys.path.insert(0,'/tmp/qdiag')
from diag import run
from qorl.envs.cupfinder import decode
settings=[(0.3,0.02),(0.1,0.02),(0.3,0.05),(0.3,0.1)]
runs=range(int(sys.argv[1]) if len(sys.argv)>1 else 5)
W=5000
for alpha,tau in settings:
    M=[];Tr=[];Lk=[];Spin=[];Lk20=[]
    for ri in runs:
        recs,snaps,log,agent=run(ri,alpha=alpha,tau=tau)
        I=np.array([r.interactions for r in recs]); A=np.array([r.actions for r in recs]); T=np.array([r.truncated for r in recs])
        steps=[e for e in log if e[0]=='S']; obs=np.array([e[1] for e in steps])
        m=[];tr=[];lk=[];sp=[];l20=[]
        for lo in range(0,30000,W):
            s=(I>lo)&(I<=lo+W); m.append(A[s].mean()); tr.append(T[s].mean())
            q=snaps[lo+W]; gap=(q.max(1,keepdims=True)-q)/tau
            lk.append(((gap>10)).sum())
            l20.append(int((gap[20,[0,1,4,5]]>10).sum()))
            # truncated episodes that end in a pure unseen spin (last 100 obs all == one unseen state)
            ends=[r.interactions-1 for r in recs if r.truncated and lo<r.interactions<=lo+W]
            sp.append(np.mean([len(set(obs[e-99:e+1]))==1 and decode(int(obs[e]))[2]==20 for e in ends]) if ends else np.nan)
        M.append(m);Tr.append(tr);Lk.append(lk);Spin.append(sp);Lk20.append(l20)
    f=lambda X,fmt: " ".join(fmt.format(x) for x in np.nanmean(np.array(X,float),0))
    print(f"alpha={alpha} tau={tau} runs={list(runs)} (per 5k window 0..30k)")
    print("  mean actions :",f(M,"{:6.0f}"))
    print("  trunc frac   :",f(Tr,"{:6.2f}"))
    print("  trunc=unseen-spin:",f(Spin,"{:6.2f}"))
    print("  locked pairs (Qmax-Q>10tau):",f(Lk,"{:6.0f}"))
    print("  locked move actions in state (0,0,20) of 4:",f(Lk20,"{:6.1f}"))
    sys.stdout.flush()
