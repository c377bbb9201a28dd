import csv, numpy as np
rows=[r for r in csv.DictReader(open('/work/main/results/episodes.csv')) if r['method']=='q']
I=np.array([int(r['interactions']) for r in rows]); A=np.array([int(r['actions']) for r in rows]); T=np.array([int(r['truncated']) for r in rows]); R=np.array([float(r['total_reward']) for r in rows]); run=np.array([int(r['run']) for r in rows])
for lo in range(0,30000,2500):
    m=(I>lo)&(I<=lo+2500)
    print(f"{lo:6d}-{lo+2500:6d} n={m.sum():4d} mean_actions={A[m].mean():6.1f} trunc={T[m].mean():.2f} reward/ep={R[m].mean():6.2f} bumps/step={-(R[m]-(1-T[m])).sum()/A[m].sum():.3f}")
print("per run mean actions per 5k bin, and trunc fraction")
for k in range(10):
    s=[]
    for lo in range(0,30000,5000):
        m=(I>lo)&(I<=lo+5000)&(run==k)
        s.append(f"{A[m].mean():5.0f}/{T[m].mean():.2f}")
    print(k," ".join(s))
