import sys, json, glob; sys.path.insert(0, '/tmp/diag/snap')
import numpy as np
from qorl.envs.cupfinder import evaluate_policy, ScriptedController
for name, seeds in (('0..99', range(100)), ('10**6+0..49', [10**6+i for i in range(50)])):
    r = evaluate_policy(ScriptedController(), seeds); print('scripted', name, r.mean_actions, r.success_rate)
for pat in ('ps+de+tr_s?', 'ps+de_s?_phi', 'ps+de_s?', 'ps_s?'):
    R = [json.load(open(f)) for f in sorted(glob.glob(f'/tmp/diag/results/{pat}.json'))]
    d = []
    for r in R:
        e = r['episodes']; a = np.mean([x[1] for x in e if x[0] <= 2000]); b = np.mean([x[1] for x in e if x[0] > 4000]); d.append(b - a)
    d = np.array(d); print(pat, 'train(4k-8k) - train(<=2k) per seed:', np.round(d).astype(int).tolist(), 'mean', round(d.mean()), 'seeds worse', int((d > 0).sum()), '/', len(d))
allc = [row.get('policy_changed_by_conv') for f in glob.glob('/tmp/diag/results/*.json') for row in json.load(open(f))['rows'] if row.get('policy_changed_by_conv') is not None]
print('checkpoints:', len(allc), 'with greedy policy changed by planning to convergence:', sum(1 for c in allc if c), 'max states changed', max(allc))
