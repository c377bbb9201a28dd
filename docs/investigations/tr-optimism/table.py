"""Compact table: for each pattern, per checkpoint mean±sd of mean-actions and success for several keys."""
import json, glob, sys, numpy as np
keys = sys.argv[1].split(',')
for pat in sys.argv[2:]:
    files = sorted(glob.glob(f'/tmp/diag/results/{pat}.json'))
    R = [json.load(open(f)) for f in files]
    print(f'== {pat}  (n={len(R)} runs)   cells: mean actions ±sd / success')
    print('    t  ' + ''.join(f'{k:>22s}' for k in keys))
    for i, t in enumerate([r['t'] for r in R[0]['rows']]):
        line = f'{t:5d}  '
        for k in keys:
            v = []
            for r in R:
                x = r['rows'][i].get(k)
                if k == 'train_win': x = (x[0], x[2]) if x and x[0] is not None else None
                if x is not None: v.append(x)
            if not v: line += f'{"-":>22s}'; continue
            v = np.array(v, float)
            line += f'{v[:,0].mean():8.0f}±{v[:,0].std():4.0f} / {v[:,1].mean():4.2f}'.rjust(22)
        print(line)
