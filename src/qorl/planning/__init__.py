"""qorl.planning: anytime planners on the learned model.

``value_iteration`` (:class:`ValueIteration`, the paper's Dyna baseline) and
``prioritized_sweeping`` (:class:`PrioritizedSweeping`, the paper's Algorithm 1);
numba kernels in ``_kernels``. Planners read the model only through
:meth:`qorl.model.tabular.TabularModel.view`.

The planning layer's defaults live here, once; the planners, the agents and
:func:`qorl.make_agent` take them from this module.
"""

#: Planner threshold theta (the paper's Prioritized Sweeping threshold, 1e-4; also
#: value iteration's convergence threshold).
DEFAULT_THETA: float = 1e-4

#: Threshold of the agents' ``theta="auto"``: theta = 1e-4 S, the paper's 1e-4 in units
#: of the reward range S (see :mod:`qorl.agents.scale_free`).
THETA_PER_SCALE: float = 1e-4

#: Initial Q of every pair (0, as the paper implies). Never-tried pairs keep it.
DEFAULT_Q_INIT: float = 0.0

#: Backups per kernel call when a deadline is given: the clock is read between
#: chunks (numba cannot read it), so this bounds the overshoot past the deadline
#: (about 256 backups, well under 0.1 ms on the 189 x 6 robot model).
DEADLINE_CHUNK = 256
