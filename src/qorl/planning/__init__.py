"""qorl.planning: anytime planners on the learned model.

``value_iteration`` (:class:`ValueIteration`, the paper's Dyna baseline) and
``prioritized_sweeping`` (:class:`PrioritizedSweeping`, the paper's Algorithm 1);
numba kernels in ``_kernels``.
"""
