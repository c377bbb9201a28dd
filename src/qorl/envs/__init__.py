"""Environments shipped with qorl, registered with Gymnasium when this package is
imported (``import qorl`` does so), as Gymnasium registers its own envs."""

from __future__ import annotations

#: CupFinder's episode horizon: ``gymnasium.make`` truncates after this many actions
#: (``TimeLimit``); :class:`qorl.envs.cupfinder.codec.TaskSpec` carries it.
CUPFINDER_MAX_EPISODE_STEPS: int = 500


def register_envs() -> None:
    """Register ``qorl/CupFinder-v0`` (idempotent; the env module loads lazily)."""
    import gymnasium

    if "qorl/CupFinder-v0" in gymnasium.registry:
        return
    gymnasium.register(
        id="qorl/CupFinder-v0",
        entry_point="qorl.envs.cupfinder.env:CupFinderEnv",
        max_episode_steps=CUPFINDER_MAX_EPISODE_STEPS,
    )


register_envs()
