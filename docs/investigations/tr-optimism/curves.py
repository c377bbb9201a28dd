"""One training run with held-out evaluation every 1000 interactions.
usage: curves.py METHOD SEED [--tau T] [--init negphi] [--n N] [--tag TAG]
Uses a frozen snapshot of /work/main/src (copied 22:18 UTC) at /tmp/diag/snap.
Records per checkpoint: greedy eval (argmax Q), tried-only greedy eval, greedy eval
after planning the current model to convergence (copy of agent), training-episode
stats in the window, and untried-action diagnostics on the greedy eval episodes.
"""
import sys, time, json, copy, argparse
sys.path.insert(0, '/tmp/diag/snap')
import numpy as np, gymnasium as gym
import qorl, qorl.training
from qorl.envs.cupfinder import potential_table, evaluate_policy

p = argparse.ArgumentParser()
p.add_argument('method'); p.add_argument('seed', type=int)
p.add_argument('--tau', type=float, default=None)
p.add_argument('--init', default='zero')
p.add_argument('--n', type=int, default=8000)
p.add_argument('--every', type=int, default=1000)
p.add_argument('--tag', default=None)
p.add_argument('--noconv', action='store_true')
a = p.parse_args()
EVAL = [10**6 + i for i in range(50)]
PHI = potential_table()
kw = {}
if a.tau is not None: kw['tau'] = a.tau
pot = PHI if a.method == 'ps+de+tr' else None
ag = qorl.make_agent(a.method, n_states=189, n_actions=6, seed=a.seed, potential=pot, **kw)
def set_init(init_row):  # init_row: per-state initial value of every Q(s, .)
    if a.method == 'q':
        ag._q[:] = init_row[:, None]; return
    pl = ag.planner
    pl._q[:] = init_row[:, None]; pl._v[:] = init_row
    if hasattr(pl, '_v_ref'): pl._v_ref[:] = init_row
if a.init == 'negphi':      # TR only: untried pairs valued as in the untransformed problem (0 - Phi)
    assert a.method == 'ps+de+tr'; set_init(-PHI)
elif a.init == 'vmax':      # all methods: optimistic at the return bound 1 of the untransformed problem
    set_init((1.0 - PHI) if a.method == 'ps+de+tr' else np.ones(189))
elif a.init == 'phi':       # non-TR: Q init = Phi(s) (Wiewiora: should equal TR with Q init 0)
    assert a.method != 'ps+de+tr'; set_init(PHI.copy())
else:
    assert a.init == 'zero'
counts = np.zeros((189, 6), dtype=np.int64)
orig_observe = ag.observe
def observe(s, act, r, s2, term):
    counts[s, act] += 1
    orig_observe(s, act, r, s2, term)
ag.observe = observe
env = gym.make("qorl/CupFinder-v0")
episodes = []
def on_episode(rec):
    episodes.append((rec.interactions, rec.actions, bool(rec.terminated)))

def qtable(agent):
    return np.asarray(agent.q, dtype=np.float64)

def tried_table(q):
    qq = np.where(counts > 0, q, -np.inf)
    none = counts.sum(1) == 0
    qq[none] = q[none]
    return np.argmax(qq, 1).astype(np.int64)

class Logger:
    def __init__(self, table):
        self.table = table; self.eps = []
    def reset(self):
        self.eps.append([])
    def act(self, obs):
        self.eps[-1].append(int(obs)); return int(self.table[obs])

def diag(q, table):
    lg = Logger(table)
    r = evaluate_policy(lg, EVAL)
    out = {}
    for name, sel in (('fail', ~r.success), ('succ', r.success)):
        obs = [o for ep, ok in zip(lg.eps, sel) if ok for o in ep]
        if not obs:
            out[name] = None; continue
        obs = np.array(obs)
        untried = (counts[obs] == 0)
        g = table[obs]
        g_untried = counts[obs, g] == 0
        out[name] = dict(steps=int(len(obs)), mean_untried=float(untried.sum(1).mean()),
                         frac_state_has_untried=float(untried.any(1).mean()),
                         frac_greedy_untried=float(g_untried.mean()),
                         distinct_states=int(len(set(obs.tolist()))),
                         action_hist=np.bincount(g, minlength=6).tolist())
    out['mean_actions'] = r.mean_actions; out['success'] = r.success_rate
    return out

rows = []
t0 = time.time()
def on_step(t):
    if t % a.every: return
    q = qtable(ag)
    g = np.argmax(q, 1).astype(np.int64)
    rg = evaluate_policy(g, EVAL)
    rt = evaluate_policy(tried_table(q), EVAL)
    row = dict(t=t, greedy=(rg.mean_actions, rg.success_rate), tried=(rt.mean_actions, rt.success_rate))
    win = [e for e in episodes if t - a.every < e[0] <= t]
    row['train_win'] = (float(np.mean([e[1] for e in win])) if win else None, len(win),
                        float(np.mean([e[2] for e in win])) if win else None)
    row['train_cum'] = float(np.mean([e[1] for e in episodes])) if episodes else None
    row['diag'] = diag(q, g)
    row['untried_pairs'] = int((counts == 0).sum()); row['states_visited'] = int((counts.sum(1) > 0).sum())
    row['q_range'] = (float(q.min()), float(q.max()))
    row['updates'] = int(ag.updates)
    if not a.noconv and a.method != 'q':
        c = copy.deepcopy(ag)
        c.observe = None
        n = c.plan(max_updates=20_000_000)
        qc = qtable(c)
        gc = np.argmax(qc, 1).astype(np.int64)
        rc = evaluate_policy(gc, EVAL)
        rct = evaluate_policy(tried_table(qc), EVAL)
        row['conv'] = (rc.mean_actions, rc.success_rate); row['conv_tried'] = (rct.mean_actions, rct.success_rate)
        row['conv_updates'] = int(n); row['policy_changed_by_conv'] = int((gc != g).sum())
    # stochastic (Boltzmann over Q at the agent's tau, no bonus, no learning) evaluation
    tau = ag.explorer.tau
    brng = np.random.default_rng(12345)
    def boltz(o, q=q):
        z = (q[o] - q[o].max()) / tau; w = np.exp(z); w /= w.sum()
        return int(brng.choice(6, p=w))
    rb = evaluate_policy(boltz, EVAL)
    row['boltz'] = (rb.mean_actions, rb.success_rate)
    if a.method == 'ps+de+tr':
        # same learned (shaped) model, untried pairs re-valued at -Phi(s) (= 0 in the untransformed problem)
        from qorl.planning.prioritized_sweeping import PrioritizedSweeping
        pl = PrioritizedSweeping(ag.model, ag.gamma, 1e-4)
        pl._q[:] = -PHI[:, None]; pl._v[:] = -PHI; pl._v_ref[:] = -PHI
        pl.plan(max_updates=20_000_000)
        qr = np.asarray(pl.q); gr = np.argmax(qr, 1).astype(np.int64)
        rr = evaluate_policy(gr, EVAL)
        row['reval'] = (rr.mean_actions, rr.success_rate); row['reval_changed'] = int((gr != g).sum())
        row['reval_q20'] = qr[20].tolist()
    row['q20'] = q[20].tolist(); row['g20'] = int(g[20]); row['n20'] = counts[20].tolist()
    row['wall'] = time.time() - t0
    rows.append(row)
    print(t, 'greedy', rg.mean_actions, rg.success_rate, 'tried', rt.mean_actions, rt.success_rate, 'boltz', row['boltz'], 'reval', row.get('reval'),
          'train', row['train_win'], 'conv', row.get('conv'), flush=True)

qorl.training.train(ag, env, interactions=a.n, max_updates_per_step=2000, seed=a.seed,
                    on_step=on_step, on_episode=on_episode)
tag = a.tag or f"{a.method}_s{a.seed}" + (f"_tau{a.tau}" if a.tau is not None else '') + ('' if a.init == 'zero' else '_' + a.init)
json.dump(dict(args=vars(a), rows=rows, episodes=episodes), open(f'/tmp/diag/results/{tag}.json', 'w'))
print('done', tag, time.time() - t0)
