"""Check: the 'paper' design built by designs.build equals qorl.make_agent with the
paper's values bit for bit (same Q after training, same updates), for every method.
(When the investigation ran, those values were make_agent's defaults.)"""
import numpy as np
import qorl
from qorl.experiments.config import paper_agent_kwargs
from qorl.training import train
from designs import DESIGNS, build
from tasks import make_env

for task in ("fl4", "taxi"):
    for m in ("q", "dyna", "ps", "ps+de"):
        env = make_env(task)
        n_s, n_a = env.observation_space.n, env.action_space.n
        a1 = qorl.make_agent(m, n_s, n_a, seed=3, **paper_agent_kwargs(m))
        a2 = build(m, DESIGNS["paper"], n_s, n_a, 100, 3)
        b = 0 if m == "q" else 2000
        train(a1, make_env(task), interactions=3000, max_updates_per_step=b, seed=7)
        train(a2, make_env(task), interactions=3000, max_updates_per_step=b, seed=7)
        same = np.array_equal(np.asarray(a1.q), np.asarray(a2.q)) and a1.updates == a2.updates
        print(task, m, "identical" if same else "DIFFERENT", a1.updates)
