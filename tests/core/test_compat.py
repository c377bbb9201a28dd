"""Upgrades of older agent configs and learn-log settings (qorl.agents.compat)."""

from __future__ import annotations

from qorl.agents import compat


def test_an_auto_epsilon_without_its_factor_gets_the_0_3_0_factor() -> None:
    old = {"epsilon": "auto", "tau": 0.02}
    assert compat.with_recorded_epsilon_factor(old) == {
        "epsilon": "auto",
        "tau": 0.02,
        "epsilon_per_scale": 0.05,
    }
    assert old == {"epsilon": "auto", "tau": 0.02}  # not changed in place
    recorded = {"epsilon": "auto", "epsilon_per_scale": 0.04}
    assert compat.with_recorded_epsilon_factor(recorded) == recorded
    assert compat.with_recorded_epsilon_factor({"epsilon": 0.02}) == {"epsilon": 0.02}


def test_a_log_that_records_its_agent_config_is_read_with_it() -> None:
    meta = {"method": "ps+de", "agent_config": {"epsilon": "auto", "theta": "auto"}}
    assert compat.logged_agent_settings(meta) == {
        "epsilon": "auto",
        "theta": "auto",
        "epsilon_per_scale": 0.05,
    }
    assert compat.logged_agent_settings({"method": "q", "seed": 3}) is None
    assert compat.logged_agent_settings({}) is None


def test_a_0_2_0_log_runs_with_that_versions_library_settings() -> None:
    assert compat.library_settings_0_2_0("q") == {
        "exploration": "boltzmann",
        "alpha_schedule": "constant",
        "q_init": 0.0,
    }
    assert compat.library_settings_0_2_0("ps+de") == {
        "epsilon": "auto",
        "epsilon_per_scale": 0.05,
    }
    compat.library_settings_0_2_0("q")["q_init"] = 1.0
    assert compat.Q_LIBRARY_0_2_0["q_init"] == 0.0  # a copy each time
