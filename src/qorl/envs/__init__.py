"""Environments shipped with qorl, registered with Gymnasium when this package is
imported (``import qorl`` does so), as Gymnasium registers its own envs."""

from __future__ import annotations

#: CupFinder's episode horizon: ``gymnasium.make`` truncates after this many actions
#: (``TimeLimit``); :class:`qorl.envs.cupfinder.codec.TaskSpec` carries it.
CUPFINDER_MAX_EPISODE_STEPS: int = 500
#: The run length of the exploration benchmarks (Strehl & Littman 2008: 5000 steps).
EXPLORATION_RUN_STEPS = 5000
#: The exploration benchmarks (``qorl.envs.exploration``), each truncated after
#: :data:`EXPLORATION_RUN_STEPS`.
_EXPLORATION_IDS = {
    "qorl/RiverSwim-v0": "qorl.envs.exploration.riverswim:RiverSwimEnv",
    "qorl/SixArms-v0": "qorl.envs.exploration.sixarms:SixArmsEnv",
    "qorl/ResetChain-v0": "qorl.envs.exploration.reset_chain:ResetChainEnv",
}


def register_envs() -> None:
    """Register ``qorl/CupFinder-v0``, the small POMDPs ``qorl/FourByThree-v0`` and
    ``qorl/CheeseMaze-v0``, and the exploration benchmarks ``qorl/RiverSwim-v0``,
    ``qorl/SixArms-v0``, ``qorl/ResetChain-v0`` (idempotent; the env modules load
    lazily)."""
    import gymnasium

    entries = [
        ("qorl/CupFinder-v0", "qorl.envs.cupfinder.env:CupFinderEnv", CUPFINDER_MAX_EPISODE_STEPS),
        ("qorl/FourByThree-v0", "qorl.envs.pomdp.four_by_three:FourByThreeEnv", 100),
        ("qorl/CheeseMaze-v0", "qorl.envs.pomdp.cheese_maze:CheeseMazeEnv", 100),
    ]
    entries += [
        (env_id, entry, EXPLORATION_RUN_STEPS) for env_id, entry in _EXPLORATION_IDS.items()
    ]
    for env_id, entry_point, limit in entries:
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=limit)


register_envs()
