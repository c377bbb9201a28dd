import json, glob, sys, numpy as np
pat = sys.argv[1]; key = sys.argv[2] if len(sys.argv) > 2 else 'greedy'
files = sorted(glob.glob(f'/tmp/diag/results/{pat}.json'))
R = [json.load(open(f)) for f in files]
ts = [r['t'] for r in R[0]['rows']]
print(pat, key, 'n_runs', len(R), [f.split('/')[-1] for f in files][:1])
def get(row, key):
    if key == 'train_win': return row['train_win'][0], row['train_win'][2]
    v = row.get(key); return v if v is not None else (np.nan, np.nan)
print(' t    mean_actions(mean±sd) [min..max]        success(mean±sd)')
for i, t in enumerate(ts):
    v = np.array([get(r['rows'][i], key) for r in R if len(r['rows']) > i], dtype=float)
    m, s = v[:, 0], v[:, 1]
    print(f"{t:5d}  {np.nanmean(m):6.1f} ± {np.nanstd(m):5.1f} [{np.nanmin(m):5.0f}..{np.nanmax(m):5.0f}]   {np.nanmean(s):.2f} ± {np.nanstd(s):.2f}")
