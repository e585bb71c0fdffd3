"""Fuzzing the settings: any ``--set`` value, learner config or scenario value gives
exit 0 or 2 with at most one line on stderr, never a traceback.

The ``--set`` values go through ``savmarl train``'s settings in process; nothing is trained
(the settings are resolved, then the run stops before the scenario is loaded), so each
example takes milliseconds. Learner configs and scenario values are built directly.
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from savmarl.cli.train import resolve_run
from savmarl.errors import SavmarlError
from savmarl.policies.config import LIMITS, LearnerConfig
from savmarl.policies.settings import LEARNER_KEYS, LEARNING_ENV, read_settings
from tests.cities import line_city

numbers = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 2**31, 2**32, 2**53, 2**63, 10**20, 1e308, -1e308]),
)
toml_values = st.one_of(
    numbers.map(repr),
    st.lists(st.integers(min_value=-(10**12), max_value=10**12), max_size=4).map(str),
    st.text(max_size=20),
    st.integers(min_value=1, max_value=200).map(lambda depth: "[" * depth + "]" * depth),
    st.sampled_from(["true", "false", "inf", "nan", "0_5", "0x10", '"x"', "{a = 1}"]),
)


def _namespace(sets: list[str]) -> argparse.Namespace:
    names = ("sharing", "weeks", "seed", "device", "network", "actions", "k", "reward",
             "decision")  # fmt: skip
    return argparse.Namespace(algorithm="dqn", config=None, set=sets, **dict.fromkeys(names, None))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(LEARNER_KEYS), value=toml_values)
def test_any_set_value_is_accepted_or_one_savmarl_error(key, value):
    try:
        config, _ = resolve_run(_namespace([f"learner.{key}={value}"]), LEARNING_ENV)
    except SavmarlError as error:
        assert "\n" not in str(error).strip()
        return
    assert isinstance(config, LearnerConfig)


@settings(max_examples=200, deadline=None)
@given(
    values=st.dictionaries(
        st.sampled_from([name for name, _, _ in LIMITS] + ["gamma", "learning_rate"]),
        numbers,
        max_size=4,
    )
)
def test_any_learner_config_is_valid_or_one_savmarl_error(values):
    try:
        LearnerConfig(**values)
    except SavmarlError:
        return


@settings(max_examples=150, deadline=None)
@given(
    field=st.sampled_from(["energy_cost_per_km", "max_wait_min", "fleet_size", "distance_km",
                           "parking_fee_per_hour", "demand_per_hour"]),
    value=numbers,
)  # fmt: skip
def test_any_scenario_value_is_valid_or_one_savmarl_error(field, value):
    city = line_city()
    n = city.n_zones
    shaped = {
        "distance_km": lambda v: np.full((n, n), v, dtype=object),
        "parking_fee_per_hour": lambda v: (v,) * n,
        "demand_per_hour": lambda v: np.full((168, n, n), v, dtype=object),
    }.get(field, lambda v: v)
    try:
        city.replace(**{field: shaped(value)})
    except SavmarlError:
        return
    except (OverflowError, TypeError) as error:  # pragma: no cover - a bug the suite reports
        pytest.fail(f"{field}={value!r}: {type(error).__name__}: {error}")


def test_read_settings_takes_a_deep_file(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("[learner]\nhidden = " + "[" * 100 + "]" * 100 + "\n")
    with pytest.raises(SavmarlError, match="nested"):
        read_settings(path)
