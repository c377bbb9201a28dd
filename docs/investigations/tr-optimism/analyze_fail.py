"""Task 2: train ps+de+tr (Q init 0) to N interactions, run the greedy policy on the 50 held-out
layouts with a logger, and inspect the failing episodes: untried actions, where the episode loops,
and whether the greedy action's model successors are states whose V comes from an untried action."""
import sys; sys.path.insert(0, '/tmp/diag/snap')
import numpy as np, gymnasium as gym, qorl, qorl.training, collections
from qorl.envs.cupfinder import potential_table, evaluate_policy, ScriptedController, decode, ACTION_NAMES
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
N = int(sys.argv[1]); seeds = [int(x) for x in sys.argv[2].split(',')]
method = sys.argv[3] if len(sys.argv) > 3 else 'ps+de+tr'
EVAL = [10**6 + i for i in range(50)]
PHI = potential_table()
print('scripted on held-out 50:', evaluate_policy(ScriptedController(), EVAL).mean_actions, evaluate_policy(ScriptedController(), EVAL).success_rate)
tot = collections.Counter()
for seed in seeds:
    ag = qorl.make_agent(method, n_states=189, n_actions=6, seed=seed, potential=PHI if method == 'ps+de+tr' else None)
    env = gym.make("qorl/CupFinder-v0")
    qorl.training.train(ag, env, interactions=N, max_updates_per_step=2000, seed=seed)
    q = np.asarray(ag.q); n = ag.model.view().sa_count.reshape(189, 6); v = q.max(1)
    g = np.argmax(q, 1)
    untried = n == 0
    # V(s) "supported by an untried action": the max of the row is attained by an untried action
    v_from_untried = np.array([untried[s][np.isclose(q[s], v[s])].any() for s in range(189)])
    class L:
        eps = []
        def reset(self): self.eps.append([])
        def act(self, o): self.eps[-1].append(int(o)); return int(g[o])
    lg = L(); L.eps = []
    r = evaluate_policy(lg, EVAL)
    for ep, ok in zip(lg.eps, r.success):
        if ok: continue
        tot['fail_eps'] += 1
        tail = ep[-100:]
        st = collections.Counter(tail)
        tot['tail_steps'] += len(tail)
        tot['tail_notseen'] += sum(1 for o in tail if decode(o)[2] == 20)
        tot['tail_turn'] += sum(1 for o in tail if g[o] in (2, 3))
        tot['tail_distinct'] += len(st)
        tot['ep_ever_seen'] += any(decode(o)[2] != 20 for o in ep)
        for o in tail:
            a = g[o]
            tot['tail_g_untried'] += untried[o, a]
            nx, pr, rw, te = ag.model.transitions(o, int(a))
            tot['tail_succ_mass_vuntried'] += float(sum(p for s2, p, t in zip(nx, pr, te) if not t and v_from_untried[s2]))
            tot['tail_state_vuntried'] += v_from_untried[o]
    # the loop states' rows (first failing episode of this seed)
    fails = [ep for ep, ok in zip(lg.eps, r.success) if not ok]
    print(f'seed {seed}: greedy {r.mean_actions:.0f}/{r.success_rate:.2f}  fails={len(fails)}  states with V from an untried action: {v_from_untried.sum()} / visited {int((n.sum(1)>0).sum())}')
    if fails:
        for o, c in collections.Counter(fails[0][-100:]).most_common(3):
            nx, pr, rw, te = ag.model.transitions(o, int(g[o]))
            print(f'   loop state {o} {decode(o)} x{c}: greedy={ACTION_NAMES[g[o]]} Q={np.round(q[o],2).tolist()} n={n[o].tolist()}  succ:',
                  [(int(s2), round(float(p), 2), round(float(v[s2]), 2), bool(v_from_untried[s2])) for s2, p, t in zip(nx, pr, te)][:5])
print('\nTOTAL over seeds', seeds, 'at', N)
T = tot['tail_steps']
print(f"failing episodes {tot['fail_eps']}; last-100-step window: not-seen {tot['tail_notseen']/T:.2f}, greedy=turn {tot['tail_turn']/T:.2f}, "
      f"distinct states per window {tot['tail_distinct']/tot['fail_eps']:.1f}, cup ever seen in ep {tot['ep_ever_seen']/tot['fail_eps']:.2f}, "
      f"greedy action untried {tot['tail_g_untried']/T:.3f}, state's V from untried {tot['tail_state_vuntried']/T:.3f}, "
      f"successor mass on states with V from untried {tot['tail_succ_mass_vuntried']/T:.3f}")
