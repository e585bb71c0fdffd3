"""Checkpoints are untrusted files: loading runs no code, and a damaged one is one clear error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from savmarl.envs.core import EnvConfig
from savmarl.envs.planner import action_table
from savmarl.errors import SavmarlError
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.checkpoint import CHECKPOINT_KEYS, load_checkpoint, restore_learner
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner
from savmarl.policies.training import check_resumable, train
from tests.payloads import Payload
from tests.policies.test_learners import one_way_city

ALL_ZONES = EnvConfig(actions="all")
CONFIG = LearnerConfig(weeks=1, episode_hours=4, learning_starts=1, batch_size=2)
TWO_WEEKS = dataclasses.replace(CONFIG, weeks=2)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A real DQN checkpoint, replay buffer included, after one short week."""
    path = tmp_path_factory.mktemp("checkpoint") / "dqn.pt"
    train(one_way_city(), CONFIG, env=ALL_ZONES, checkpoint=path)
    return path


def _raw(path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def test_a_checkpoint_holds_only_tensors_and_plain_data(checkpoint):
    torch.load(checkpoint, weights_only=True)  # no allowlist needed for what savmarl writes now
    saved = load_checkpoint(checkpoint)
    assert isinstance(saved["learner"]["buffer"]["states"], torch.Tensor)
    assert len(saved["scenario_sha256"]) == 64


def test_a_planted_pickle_payload_is_refused_and_never_runs(checkpoint, tmp_path):
    saved = _raw(checkpoint)
    live = tmp_path / "live-marker"
    saved["weeks"][0]["extra"] = Payload(live)
    planted = tmp_path / "planted.pt"
    torch.save(saved, planted)
    _raw(planted)  # the payload is live: the old, trusting load runs it
    assert live.exists()
    live.unlink()
    with pytest.raises(SavmarlError, match=r"planted\.pt: refused: it holds the Python object"):
        load_checkpoint(planted)
    assert not live.exists()
    # every way in refuses it: a trained policy and a resumed training
    table = action_table(one_way_city(), "all")
    with pytest.raises(SavmarlError, match="refused"):
        make_policy("dqn", PolicyContext(one_way_city(), table, planted))
    with pytest.raises(SavmarlError, match="refused"):
        train(one_way_city(), TWO_WEEKS, env=ALL_ZONES, checkpoint=planted)
    assert not live.exists()


def test_an_older_checkpoint_with_numpy_arrays_still_loads(checkpoint, tmp_path):
    saved = _raw(checkpoint)
    buffer = saved["learner"]["buffer"]
    for name, value in buffer.items():
        if isinstance(value, torch.Tensor):
            buffer[name] = value.numpy()  # as checkpoints were written before
    old = tmp_path / "old.pt"
    torch.save(saved, old)
    with pytest.raises(Exception, match="Weights only load failed"):
        torch.load(old, weights_only=True)  # numpy arrays need the allowlist
    loaded = load_checkpoint(old)
    learner = make_learner(2, 2, CONFIG)
    restore_learner(old, loaded, learner)
    assert np.array_equal(learner.buffer.states[: learner.buffer.size], buffer["states"])


def _damaged(saved: dict, damage: str) -> dict:
    network = saved["learner"]["network"]
    first = next(iter(network))
    if damage in CHECKPOINT_KEYS:
        del saved[damage]
    elif damage == "network":
        del saved["learner"]["network"]
    elif damage == "a missing weight":
        del network[first]
    elif damage == "a weight of the wrong shape":
        network[first] = torch.zeros(3, 3)
    elif damage == "a NaN weight":
        network[first] = torch.full_like(network[first], float("nan"))
    elif damage == "an infinite target weight":
        target = saved["learner"]["target"]
        target[first] = torch.full_like(target[first], float("inf"))
    elif damage == "a weight that is not a tensor":
        network[first] = [1.0, 2.0]
    elif damage == "a damaged week record":
        saved["weeks"][0] = {"week": 0}
    elif damage == "a replay buffer of the wrong shape":
        saved["learner"]["buffer"]["states"] = torch.zeros(1, 99)
    elif damage == "a NaN in the replay buffer":
        saved["learner"]["buffer"]["rewards"][:] = float("nan")
    elif damage == "a replay buffer position out of range":
        saved["learner"]["buffer"]["position"] = -5
    elif damage == "a string for steps":
        saved["learner"]["steps"] = "12"
    else:  # pragma: no cover
        raise AssertionError(damage)
    return saved


DAMAGES = [
    *CHECKPOINT_KEYS[1:],  # "format" missing is "not a savmarl checkpoint", checked below
    "network",
    "a missing weight",
    "a weight of the wrong shape",
    "a NaN weight",
    "an infinite target weight",
    "a weight that is not a tensor",
    "a damaged week record",
    "a replay buffer of the wrong shape",
    "a NaN in the replay buffer",
    "a replay buffer position out of range",
    "a string for steps",
]


@pytest.mark.parametrize("damage", DAMAGES)
def test_a_malformed_checkpoint_is_one_clear_error(checkpoint, tmp_path, damage):
    bad = tmp_path / "bad.pt"
    torch.save(_damaged(_raw(checkpoint), damage), bad)
    with pytest.raises(SavmarlError, match=r"^checkpoint .*bad\.pt: "):
        saved = load_checkpoint(bad)
        restore_learner(bad, saved, make_learner(2, 2, CONFIG))
    table = action_table(one_way_city(), "all")
    with pytest.raises(SavmarlError, match=r"bad\.pt"):
        make_policy("dqn", PolicyContext(one_way_city(), table, bad))


@pytest.mark.parametrize(
    "content", [b"", b"not a checkpoint", b"PK\x03\x04" + b"\0" * 40, "list", "format 2"]
)
def test_a_file_that_is_no_checkpoint_is_one_clear_error(tmp_path, content):
    bad = tmp_path / "bad.pt"
    if content == "list":
        torch.save([1, 2, 3], bad)
    elif content == "format 2":
        torch.save({"format": 2}, bad)
    else:
        bad.write_bytes(content)
    with pytest.raises(SavmarlError, match=r"bad\.pt"):
        load_checkpoint(bad)
    with pytest.raises(SavmarlError, match="a folder"):
        load_checkpoint(tmp_path)


def test_resuming_on_changed_scenario_content_is_refused(tmp_path):
    checkpoint = tmp_path / "dqn.pt"
    city = one_way_city()
    train(city, TWO_WEEKS, env=ALL_ZONES, checkpoint=checkpoint)
    saved = _raw(checkpoint)
    saved["weeks"] = saved["weeks"][:1]  # as if killed after its first week
    torch.save(saved, checkpoint)
    busier = city.replace(demand_per_hour=city.demand_per_hour * 3)  # same name, other demand
    assert busier.name == city.name and busier.content_digest() != city.content_digest()
    with pytest.raises(SavmarlError, match="made on other scenario content"):
        train(busier, TWO_WEEKS, env=ALL_ZONES, checkpoint=checkpoint)
    with pytest.raises(SavmarlError, match="made on other scenario content"):
        check_resumable(checkpoint, busier, TWO_WEEKS, ALL_ZONES)
    # the unchanged scenario still resumes
    assert len(check_resumable(checkpoint, city, TWO_WEEKS, ALL_ZONES)) == 1
    assert len(train(city, TWO_WEEKS, env=ALL_ZONES, checkpoint=checkpoint).weeks) == 2


def test_a_checkpoint_that_cannot_be_written_leaves_no_temporary_file(tmp_path, monkeypatch):
    def full_disk(*args, **kwargs):
        raise RuntimeError("PytorchStreamWriter failed writing file data/0: file write failed")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(SavmarlError, match=r"dqn\.pt: could not be written .*disk full"):
        train(one_way_city(), CONFIG, env=ALL_ZONES, checkpoint=tmp_path / "dqn.pt")
    assert list(tmp_path.iterdir()) == []


CHANGED_OPTION = {
    "actions": "nearest",  # the checkpoint's run had "all" (and k=4, too many for 2 zones)
    "k": 2,
    "decision": "distribution",
    "move_parked": True,
    "reward": "total_cost",
    "observation": "extended",
    "start_hour": 5,
    "step_minutes": 30,
    "matching": "zone",
    "patience": "step",
}
"""One other valid value for every env option that changes what is learnt."""


def test_every_learnt_env_option_is_one_a_resume_compares():
    """A field added to `EnvConfig` is compared on resume unless it is marked NOT_LEARNT: this
    list must then grow with it, and the test below covers it."""
    assert sorted(EnvConfig().learnt()) == sorted(CHANGED_OPTION)


@pytest.mark.parametrize("option", sorted(CHANGED_OPTION))
def test_resuming_with_any_changed_env_option_is_refused(checkpoint, option):
    """The checkpoint's run is done; the same run with one env option changed must not be
    answered with its old result (``move_parked`` once was), whatever the option."""
    changes = {option: CHANGED_OPTION[option]} | ({"k": 2} if option == "actions" else {})
    changed = ALL_ZONES.replace(**changes)
    with pytest.raises(SavmarlError) as refused:
        check_resumable(checkpoint, one_way_city(), CONFIG, changed)
    message = str(refused.value)
    assert message.startswith((f"env.{option} (resuming", f"{option}:")), message
    assert "\n" not in message
    with pytest.raises(SavmarlError, match=rf"^(env\.)?{option}\b"):
        train(one_way_city(), CONFIG, env=changed, checkpoint=checkpoint)
    assert len(check_resumable(checkpoint, one_way_city(), CONFIG, ALL_ZONES)) == 1


def test_the_same_run_writes_the_same_checkpoint_bytes(checkpoint, tmp_path):
    """The atomic write's temporary file has a random name; the checkpoint's bytes must not
    depend on it, so that a run repeated, or resumed, writes the file it wrote before."""
    again = tmp_path / "again.pt"
    train(one_way_city(), CONFIG, env=ALL_ZONES, checkpoint=again)
    assert again.read_bytes() == checkpoint.read_bytes()
