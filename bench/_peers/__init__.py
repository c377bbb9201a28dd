"""Helpers of ``bench/peers.py``: qorl side by side with Stable-Baselines3.

* :mod:`_peers.adapter`: another library's model as a qorl ``Policy``, observation
  transforms, tabulation (imports neither torch nor Stable-Baselines3);
* :mod:`_peers.discretize`: the bench's stand-in discretizer for Box observations;
* :mod:`_peers.tasks`: the six tasks, their thresholds, budgets and evaluation grids;
* :mod:`_peers.zoo`: the rl-baselines3-zoo hyperparameters used, copied as data;
* :mod:`_peers.methods`: the methods (qorl, a textbook Q-learning, SB3 DQN and PPO);
* :mod:`_peers.run`: one run of one method on one task, and the timing-only run;
* :mod:`_peers.report`: results -> CSV, JSON, markdown table, figure.
"""
