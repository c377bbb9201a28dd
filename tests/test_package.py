"""The public surface of ``import qorl``: every advertised name resolves."""

from __future__ import annotations

import gymnasium
import pytest

import qorl


@pytest.mark.parametrize("name", sorted(qorl._LAZY))
def test_public_name_resolves(name: str) -> None:
    assert getattr(qorl, name) is not None
    assert name in qorl.__all__


def test_all_lists_exactly_the_public_names() -> None:
    assert sorted(qorl.__all__) == sorted([*qorl._LAZY, "register_envs", "__version__"])


def test_unknown_attribute_raises() -> None:
    with pytest.raises(AttributeError, match="no_such_name"):
        qorl.no_such_name  # noqa: B018


def test_cupfinder_is_registered() -> None:
    assert "qorl/CupFinder-v0" in gymnasium.registry
    qorl.register_envs()  # idempotent
    assert gymnasium.registry["qorl/CupFinder-v0"].max_episode_steps == 500
