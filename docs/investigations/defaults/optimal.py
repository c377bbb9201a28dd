"""Compute J* (best stationary policy under the time limit) and the gamma table -> optimal.json.

Usage: python optimal.py
"""

from __future__ import annotations

import json

from tasks import HERE, TOY, TrueModel, compute_optimum

out = {}
for task in TOY:
    res = compute_optimum(task)
    out[task] = res
    g = res["gamma_optimal_returns"]
    print(
        f"{task}: H={res['H']} J*={res['optimum_stationary']:.6f} "
        f"(from {res['start_candidate']}, {res['coordinate_ascent_passes']} passes) "
        f"non-stationary bound={res['upper_bound_nonstationary']:.6f} "
        f"uniform random={res['uniform_random']:.4f}",
        flush=True,
    )
    print("   gamma-optimal policy's H-step return: "
          + ", ".join(f"{k}: {v:.4f}" for k, v in g.items()), flush=True)
    # the policy must be stable under the horizon: check it against its own recomputation
    m = TrueModel(task)
    import numpy as np

    assert abs(m.policy_return(np.array(res["optimum_policy"])) - res["optimum_stationary"]) < 1e-9
(HERE / "optimal.json").write_text(json.dumps(out, indent=1))
