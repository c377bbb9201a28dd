"""Instrumented Q-learning runs on CupFinder, seeded exactly like qorl.experiments.runner.run_one."""
import sys, json, numpy as np, gymnasium as gym
import qorl
from qorl.experiments.config import ExperimentConfig, run_seed_sequence
from qorl.experiments.runner import make_env, make_run_agent
from qorl.training import train
from qorl.envs.cupfinder import decode

class Rec(gym.Wrapper):
    def __init__(s, env): super().__init__(env); s.log=[]
    def reset(s, **kw):
        o,i=s.env.reset(**kw); s.log.append(('R',o,-1,0.0,i['pose'])); return o,i
    def step(s,a):
        o,r,te,tr,i=s.env.step(a); s.log.append(('S',o,int(a),r,i['pose'],te,tr)); return o,r,te,tr,i

def run(run_index, alpha=0.3, tau=0.02, interactions=30000, snap=500, method='q'):
    cfg = ExperimentConfig(tau=tau)
    spec = cfg.method(method)
    agent_seed, env_seed = run_seed_sequence(cfg.master_seed, method, run_index).spawn(2)
    env = Rec(make_env(cfg))
    agent = make_run_agent(cfg, spec, 189, 6, agent_seed)
    if alpha != 0.3: agent.alpha = alpha
    reset_seed = int(env_seed.generate_state(1)[0])
    snaps = {}
    def on_step(t):
        if t % snap == 0: snaps[t] = np.array(agent.q).copy()
    recs = train(agent, env, interactions=interactions, max_updates_per_step=None, seed=reset_seed, on_step=on_step)
    return recs, snaps, env.log, agent
