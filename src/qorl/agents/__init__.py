"""qorl.agents: learners built from the model, planners, exploration and shaping.

``base`` (the :class:`Agent` contract), ``q_learning`` (:class:`QLearningAgent`),
``model_based`` (:class:`ModelBasedAgent`: Dyna, PS, PS+DE, PS+DE+TR), ``registry``
(:func:`make_agent`, ``METHODS``, ``DEFAULT_TAU``), ``persistence`` (save / load).
"""
