"""Optimism propagation check: for ps+de+tr (Q init 0) the implied untransformed value
V(s)+Phi(s) should be <= 1 (rewards are <= +1, terminal). Count visited states where it exceeds 1,
and the same for the re-valued planner (untried pairs at -Phi, same model). Also for ps+de: V(s) > 1."""
import sys; sys.path.insert(0, '/tmp/diag/snap')
import numpy as np, gymnasium as gym, qorl, qorl.training
from qorl.envs.cupfinder import potential_table
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
PHI = potential_table()
seeds = [0, 1, 2, 3, 4]
res = {}
for method in ('ps+de+tr', 'ps+de'):
    for seed in seeds:
        ag = qorl.make_agent(method, n_states=189, n_actions=6, seed=seed, potential=PHI if method == 'ps+de+tr' else None)
        env = gym.make("qorl/CupFinder-v0")
        def on_step(t):
            if t % 2000: return
            q = np.asarray(ag.q); n = ag.model.view().sa_count.reshape(189, 6); vis = n.sum(1) > 0
            phi = PHI if method == 'ps+de+tr' else 0 * PHI
            vo = q.max(1) + phi
            row = [float((vo[vis] > 1.0).mean()), float(np.median(vo[vis]))]
            if method == 'ps+de+tr':
                pl = PrioritizedSweeping(ag.model, ag.gamma, 1e-4)
                pl._q[:] = -PHI[:, None]; pl._v[:] = -PHI; pl._v_ref[:] = -PHI; pl.plan(max_updates=20_000_000)
                vr = np.asarray(pl.q).max(1) + PHI
                row += [float((vr[vis] > 1.0).mean()), float(np.median(vr[vis]))]
            res.setdefault((method, t), []).append(row)
        qorl.training.train(ag, env, interactions=8000, max_updates_per_step=2000, seed=seed, on_step=on_step)
print('method t : frac visited states with implied V_orig>1 (mean over seeds), median implied V_orig [, same for re-valued model]')
for k, v in sorted(res.items()):
    print(k, np.round(np.mean(v, 0), 3).tolist(), ' min/max frac:', round(min(x[0] for x in v), 2), round(max(x[0] for x in v), 2))
