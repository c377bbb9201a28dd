"""Environments shipped with qorl, registered with Gymnasium when this package is
imported (``import qorl`` does so), as Gymnasium registers its own envs."""

from __future__ import annotations

#: CupFinder's episode horizon: ``gymnasium.make`` truncates after this many actions
#: (``TimeLimit``); :class:`qorl.envs.cupfinder.codec.TaskSpec` carries it.
CUPFINDER_MAX_EPISODE_STEPS: int = 500


def register_envs() -> None:
    """Register ``qorl/CupFinder-v0`` and the small POMDPs ``qorl/FourByThree-v0``,
    ``qorl/CheeseMaze-v0`` (idempotent; the env modules load lazily)."""
    import gymnasium

    for env_id, entry_point, limit in (
        ("qorl/CupFinder-v0", "qorl.envs.cupfinder.env:CupFinderEnv", CUPFINDER_MAX_EPISODE_STEPS),
        ("qorl/FourByThree-v0", "qorl.envs.pomdp.four_by_three:FourByThreeEnv", 100),
        ("qorl/CheeseMaze-v0", "qorl.envs.pomdp.cheese_maze:CheeseMazeEnv", 100),
    ):
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=limit)


register_envs()
