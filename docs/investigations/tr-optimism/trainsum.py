"""Training-episode (paper Fig. 2b-style) summary per config: mean actions of training episodes that
ended in interactions (0,2000], (2000,4000], (4000,8000]; episodes completed in 8000; spread over seeds."""
import json, glob, sys, numpy as np
print(f"{'config':26s} n  {'eps<=2k':>12s} {'2k-4k':>12s} {'4k-8k':>12s} {'#episodes/8k':>13s}  greedy@2k  greedy@8k  (mean±sd over seeds)")
for pat in sys.argv[1:]:
    R = [json.load(open(f)) for f in sorted(glob.glob(f'/tmp/diag/results/{pat}.json'))]
    def w(r, lo, hi):
        x = [e[1] for e in r['episodes'] if lo < e[0] <= hi]; return np.mean(x) if x else np.nan
    cols = [np.array([w(r, lo, hi) for r in R]) for lo, hi in ((0, 2000), (2000, 4000), (4000, 8000))]
    ne = np.array([len(r['episodes']) for r in R])
    g2 = np.array([r['rows'][1]['greedy'][0] for r in R]); g8 = np.array([r['rows'][7]['greedy'][0] for r in R])
    f = lambda v: f"{np.nanmean(v):5.0f}±{np.nanstd(v):4.0f}"
    print(f"{pat:26s} {len(R):2d} {f(cols[0]):>12s} {f(cols[1]):>12s} {f(cols[2]):>12s} {f(ne):>13s}  {f(g2)} {f(g8)}")
