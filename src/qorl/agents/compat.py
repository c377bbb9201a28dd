"""Every upgrade of an agent file or a ``qorl learn`` log written by an older qorl.

An older file or log is read with the settings it ran with, so that it continues
exactly as it would have under the version that wrote it. What each version left out,
and how it is filled in:

=============  ==========================  ==========================================
written by     what it lacks               read as
=============  ==========================  ==========================================
0.1.0          ``q_init`` in the config    ``q_init=0.0``: every value was a number
               (agent files)               and Q started at 0
0.1.0, 0.2.0   Q-learning's                ``alpha_schedule="constant"`` (its only
               ``alpha_schedule``          step); its ``q_init="auto"`` meant 0, so
               (agent files)               ``0.0``; its ``reward_scale`` of 4 numbers
                                           gains the optimistic value 0 as a fifth
0.2.0          ``agent_config`` in a       that version's library settings: Q-learning
               learn log's meta            :data:`Q_LIBRARY_0_2_0`, the model-based
                                           methods ``epsilon="auto"``
0.2.0, 0.3.0   ``epsilon_per_scale`` with  :data:`EPSILON_PER_SCALE_0_3_0` (0.05 S,
               an ``"auto"`` epsilon       one factor for every agent)
               (agent files, learn logs)
=============  ==========================  ==========================================

:func:`upgrade_agent_file` is what :func:`qorl.agents.persistence.load_agent` reads
a file through; :func:`logged_agent_settings` and :func:`library_settings_0_2_0` are
what ``qorl learn --resume`` rebuilds a logged run's agent with (checkpoints inside
the log are agent files, read through :func:`upgrade_agent_file`). Files and logs of
the current version pass through unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from qorl.agents.agent_file import AgentFile
from qorl.agents.scale_free import is_auto

#: The factor qorl 0.2.0 and 0.3.0 used for every agent's ``epsilon="auto"`` (files and
#: logs of those versions record no factor and are read with this one).
EPSILON_PER_SCALE_0_3_0: float = 0.05

#: What ``--settings library`` gave Q-learning before its optimism and unbiased step
#: (qorl 0.2.0): the settings of a logged run that does not record its agent's config.
Q_LIBRARY_0_2_0: dict[str, Any] = {
    "exploration": "boltzmann",
    "alpha_schedule": "constant",
    "q_init": 0.0,
}


def with_recorded_epsilon_factor(config: Mapping[str, Any]) -> dict[str, Any]:
    """An agent config with the bonus factor its ``"auto"`` epsilon ran with.

    Configs written before the factor was recorded (qorl 0.2.0, 0.3.0: saved agent
    files and ``qorl learn`` logs) had one factor for every agent,
    :data:`EPSILON_PER_SCALE_0_3_0`; a config that records its
    factor, or has a numeric epsilon, is returned unchanged (as a new dict).
    """
    upgraded = dict(config)
    if is_auto(upgraded.get("epsilon")) and "epsilon_per_scale" not in upgraded:
        upgraded["epsilon_per_scale"] = EPSILON_PER_SCALE_0_3_0
    return upgraded


def upgrade_agent_file(file: AgentFile) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The saved config and arrays, with what older files left out set to what they ran
    with (the table above: 0.1.0's ``q_init``, 0.1.0/0.2.0 Q-learning's step, optimism
    and reward scale, 0.2.0/0.3.0's bonus factor). New dict and arrays mapping; the
    file is not changed."""
    defaults = {} if file.agent_class == "ActorCriticAgent" else {"q_init": 0.0}
    config = with_recorded_epsilon_factor({**defaults, **file.config})
    arrays = dict(file.arrays)
    if file.agent_class == "QLearningAgent" and "alpha_schedule" not in config:
        config["alpha_schedule"] = "constant"
        if config["q_init"] == "auto":
            config["q_init"] = 0.0
        scale = arrays.get("reward_scale")
        if scale is not None and np.shape(scale) == (4,):
            arrays["reward_scale"] = np.append(scale, 0.0)
    return config, arrays


def logged_agent_settings(meta: Mapping[str, Any]) -> dict[str, Any] | None:
    """The agent keywords a learn log's ``meta`` records (``agent_config``), with the
    bonus factor its ``"auto"`` epsilon ran with; None if it records none (a new run,
    or a log of qorl 0.2.0: see :func:`library_settings_0_2_0`)."""
    if "agent_config" not in meta:
        return None
    return with_recorded_epsilon_factor(meta["agent_config"])


def library_settings_0_2_0(method: str) -> dict[str, Any]:
    """The agent keywords ``--settings library`` meant in qorl 0.2.0 for ``method``
    (a name of :data:`qorl.agents.registry.METHODS`): what a log of that version,
    which records no agent config, ran with."""
    old = dict(Q_LIBRARY_0_2_0) if method == "q" else {"epsilon": "auto"}
    return with_recorded_epsilon_factor(old)
