"""qorl.agents: learners built from the model, planners, exploration and shaping.

``base`` (the :class:`Agent` contract, persistence included), ``q_learning``
(:class:`QLearningAgent`), ``model_based`` (:class:`ModelBasedAgent`: Dyna, PS, PS+DE,
PS+DE+TR), ``registry`` (:func:`make_agent`, ``METHODS``), ``agent_file`` (the
``.npz`` container) and ``persistence`` (:func:`load_agent`).

The agents layer's own default lives here; the others come from the layers below
(``qorl.exploration``, ``qorl.planning``, ``qorl._validation.DEFAULT_GAMMA``).
"""

#: Q-learning's learning rate alpha (the paper's 0.3, the best in [0.1, 0.8]).
DEFAULT_ALPHA: float = 0.3
