"""Check: the exact H-step return from P agrees with a Monte-Carlo estimate (4000 episodes)."""
import json
import numpy as np
from run import mc_eval
from tasks import HERE, TrueModel, make_env

opt = json.loads((HERE / "optimal.json").read_text())
for task in ("taxi", "cliff", "fl4", "fl8"):
    m = TrueModel(task)
    env = make_env(task)
    assert env.spec.max_episode_steps == m.H, (task, env.spec.max_episode_steps, m.H)
    for name, pi in (("optimum", np.array(opt[task]["optimum_policy"])),
                     ("gamma=0.95", m.gamma_optimal(0.95))):
        ev = mc_eval(env, pi, episodes=4000, base=50_000)
        j = m.policy_return(pi)
        se = ev["std"] / np.sqrt(4000)
        print(f"{task} {name}: exact {j:.4f}  MC {ev['mean']:.4f} +- {se:.4f} (1 s.e.)")
