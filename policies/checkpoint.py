"""The checkpoint format: writing it atomically, reading it safely, and checking that it fits.

A checkpoint holds a run's whole training state (`save_checkpoint`). It is read with torch's
weights-only unpickler, so a file from elsewhere cannot run code (`load_checkpoint`); it
resumes only the run that wrote it (`check_compatible`); and every trained policy plays one
through `load_trained`.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from savmarl.envs.core import EnvConfig
from savmarl.envs.planner import observation_size, stay_actions
from savmarl.errors import ConfigError, SavmarlError, error_cause, short
from savmarl.io import atomic_output, check_regular_file, make_folder
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner
from savmarl.policies.learning import Learner
from savmarl.policies.records import EvalRecord, WeekRecord
from savmarl.scenario import Scenario
from savmarl.validation import check_choice, check_memory
from savmarl.vocabulary import DECISIONS, OBSERVATIONS

CHECKPOINT_FORMAT = 1


def save_checkpoint(
    path: Path,
    config: LearnerConfig,
    meta: dict[str, Any],
    learner,
    records: list[WeekRecord],
    evaluations: list[EvalRecord] = (),
    validations: list[EvalRecord] = (),
    selected: dict[str, Any] | None = None,
) -> None:
    """Write the whole training state to ``path`` atomically (temp file, then rename).

    ``selected`` is the network chosen on the validation weeks so far: its ``after_week``,
    ``cost`` and ``network`` weights."""
    make_folder(path.parent)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": config.as_dict(),
        **meta,
        "n_zones": learner.n_zones,
        "n_actions": learner.n_actions,
        "learner": learner.state_dict(),
        "weeks": [dataclasses.asdict(r) for r in records],
        "evaluations": [dataclasses.asdict(r) for r in evaluations],
    }
    if validations:  # absent, as in checkpoints from before validation weeks, without them
        payload["validations"] = [dataclasses.asdict(r) for r in validations]
    if selected is not None:
        payload["selected"] = selected
    with atomic_output(path) as temporary:
        try:
            # through a file object: torch names the archive's folder after a path it is given,
            # and the temporary file's name is random, so the same state would differ in bytes
            with open(temporary, "wb") as handle:
                torch.save(payload, handle)
        except RuntimeError as error:  # torch reports a full disk as a RuntimeError
            raise SavmarlError(
                f"checkpoint {path}: could not be written ({error_cause(error, 'write failed')}); "
                "is the disk full?"
            ) from None


CHECKPOINT_KEYS = ("format", "config", "scenario", "n_zones", "n_actions", "learner", "weeks")
"""The keys every checkpoint holds (it may hold the env options of `env_meta` and
`EPISODE_OPTIONS`, the scenario's ``scenario_sha256``, the ``evaluations``, the ``validations``
and the ``selected`` network too)."""

CHECKPOINT_GLOBALS = (
    np._core.multiarray._reconstruct,
    # the same function as numpy 1 names it, in checkpoints written under numpy 1
    (np._core.multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),
    np.ndarray,
    np.dtype,
    np.dtypes.Float32DType,
    np.dtypes.Float64DType,
    np.dtypes.Int64DType,
    np.dtypes.Int8DType,
)
"""The only Python objects besides tensors and plain data a checkpoint may hold: the numpy
arrays of checkpoints written before replay buffers were saved as tensors. Anything else (a
planted ``__reduce__`` payload, say) is refused by torch's weights-only unpickler unrun."""


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read a checkpoint written by `save_checkpoint`; a bad file is one clear error.

    The file is read with torch's weights-only unpickler, which builds tensors, plain
    containers and numbers and the numpy types of `CHECKPOINT_GLOBALS`, and refuses to call
    anything else: a checkpoint from elsewhere cannot run code. Its keys and their types are
    checked here; `restore_learner` checks the shapes and that every weight is finite.
    """
    path = Path(path)
    try:
        check_archive(path)
        with torch.serialization.safe_globals(list(CHECKPOINT_GLOBALS)):
            saved = torch.load(path, map_location="cpu", weights_only=True)
    except SavmarlError:
        raise
    except FileNotFoundError:
        raise SavmarlError(f"checkpoint {path}: no such file") from None
    except IsADirectoryError:
        raise SavmarlError(f"checkpoint {path}: a folder, not a checkpoint file") from None
    except OSError as error:
        raise SavmarlError(f"checkpoint {path}: {error.strerror or error}") from None
    except pickle.UnpicklingError as error:
        # torch words it "Unsupported global: GLOBAL x" or "unsupported GLOBAL x whose module"
        found = re.search(r"GLOBAL ([\w.]+)", str(error))
        if found is None:
            raise SavmarlError(f"checkpoint {path}: unreadable (UnpicklingError)") from None
        raise SavmarlError(
            f"checkpoint {path}: refused: it holds the Python object {found.group(1)}, which "
            "could run code on loading; savmarl loads only tensors and plain data"
        ) from None
    except Exception as error:  # torch raises many types for a damaged file
        raise SavmarlError(f"checkpoint {path}: unreadable ({type(error).__name__})") from None
    if not isinstance(saved, dict) or saved.get("format") != CHECKPOINT_FORMAT:
        raise SavmarlError(f"checkpoint {path}: not a savmarl checkpoint of format 1")
    _check_structure(path, saved)
    return saved


def check_archive(path: Path) -> None:
    """Refuse, before torch reads a byte of it, a checkpoint that is not a plain file (a FIFO
    would block forever), is larger than the memory budget, or whose zip members are
    compressed (torch writes them stored; a compressed one could expand without bound) or
    declare more bytes than the budget. A file that is not a zip is left for torch to refuse."""
    import zipfile

    status = check_regular_file(path, "checkpoint")
    check_memory("checkpoint", str(path), float(status.st_size), "file", error=_checkpoint_error)
    if not zipfile.is_zipfile(path):
        return
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
    except (zipfile.BadZipFile, ValueError, EOFError):
        return  # torch reports the damage
    if any(m.compress_type != zipfile.ZIP_STORED for m in members):
        raise SavmarlError(
            f"checkpoint {path}: refused: it holds compressed members (savmarl writes "
            "checkpoints uncompressed, and a compressed member could expand without bound)"
        )
    declared = float(sum(m.file_size for m in members))
    check_memory("checkpoint", str(path), declared, "contents", error=_checkpoint_error)


def _checkpoint_error(field: str, value: Any, expected: str) -> SavmarlError:
    return SavmarlError(f"{field} {value}: expected {expected}")


def _check_structure(path: Path, saved: dict[str, Any]) -> None:
    """Every key a checkpoint needs, with the type it needs, before anything reads it."""

    def need(where: dict, key: str, kind: type | tuple[type, ...], label: str) -> Any:
        if key not in where:
            raise SavmarlError(f"checkpoint {path}: missing {label}")
        value = where[key]
        if not isinstance(value, kind) or isinstance(value, bool) and kind is int:
            raise SavmarlError(f"checkpoint {path}: {label} is a {type(value).__name__}")
        return value

    for key in CHECKPOINT_KEYS:
        kind = {"config": dict, "scenario": str, "learner": dict, "weeks": list}.get(key, int)
        need(saved, key, kind, f"key {key!r}")
    learner = saved["learner"]
    for key, kind in (("network", dict), ("optimizer", dict), ("rng", dict), ("steps", int),
                      ("updates", int)):  # fmt: skip
        need(learner, key, kind, f"key 'learner.{key}'")
    for name, tensor in learner["network"].items():
        if not isinstance(tensor, torch.Tensor):
            raise SavmarlError(f"checkpoint {path}: weight {name} is not a tensor")
    # a record stored before a KPI was added lacks it and reads with its default; an unknown
    # field, or a missing one without a default, is refused here, naming the field
    for key, record_class in (("weeks", WeekRecord), ("evaluations", EvalRecord),
                              ("validations", EvalRecord)):  # fmt: skip
        rows = saved.get(key, [])
        if not isinstance(rows, list):
            raise SavmarlError(f"checkpoint {path}: key {key!r} is a {type(rows).__name__}")
        for row, record in enumerate(rows):
            where = f"checkpoint {path}: {_record_label(key, row)}"
            if not isinstance(record, dict):
                raise SavmarlError(f"{where} is a {type(record).__name__}, not a record")
            problem = record_class.stored_problem(list(record))
            if problem is not None:
                raise SavmarlError(f"{where} {problem}")
    if "selected" in saved:
        selected = need(saved, "selected", dict, "key 'selected'")
        need(selected, "after_week", int, "key 'selected.after_week'")
        need(selected, "cost", float, "key 'selected.cost'")
        for name, tensor in need(selected, "network", dict, "key 'selected.network'").items():
            if not isinstance(tensor, torch.Tensor):
                raise SavmarlError(f"checkpoint {path}: selected weight {name} is not a tensor")


def restore_learner(path: str | os.PathLike, saved: dict[str, Any], learner) -> None:
    """Load a checkpoint's learner state into ``learner``, checking that it fits.

    Wrong shapes, a missing tensor or a NaN or infinite weight are one `SavmarlError` naming
    the file: such a network would act on garbage without a word.
    """
    state = saved["learner"]
    for group in ("network", "target", "value"):
        check_finite_weights(path, group, state.get(group) or {})
    try:
        learner.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError, TypeError, IndexError) as error:
        raise SavmarlError(
            f"checkpoint {path}: does not fit this learner ({error_cause(error)})"
        ) from None


def check_finite_weights(path: str | os.PathLike, group: str, weights: dict[str, Any]) -> None:
    """A NaN or infinite weight among a checkpoint's ``group`` is one `SavmarlError`."""
    for name, tensor in weights.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point():
            if not torch.isfinite(tensor).all():
                raise SavmarlError(
                    f"checkpoint {path}: weight {group}.{name} holds NaN or infinite values"
                )


def _record_label(key: str, row: int) -> str:
    return f"week {row}" if key == "weeks" else f"{key} row {row}"


def check_saved_weeks(path: str | os.PathLike, saved: dict[str, Any], weeks: int) -> None:
    """A checkpoint's week records are weeks 0, 1, ... in order and no more than the run's
    ``weeks``: anything else did not come from this run, and resuming it would write a
    wrong ``weeks.csv``."""
    rows = saved["weeks"]
    if len(rows) > weeks:
        raise SavmarlError(
            f"checkpoint {path}: holds {len(rows)} finished weeks, more than the {weeks} this run "
            "trains: it is not this run's"
        )
    for index, record in enumerate(rows):
        if record.get("week") != index:
            raise SavmarlError(
                f"checkpoint {path}: {_record_label('weeks', index)} is numbered "
                f"{short(record.get('week'))}, expected {index} (weeks in order from 0)"
            )


def saved_weeks(path: str | os.PathLike, saved: dict[str, Any]) -> list[WeekRecord]:
    """The week records of a checkpoint; a KPI added since it was written takes its default."""
    return [
        WeekRecord.from_stored(r, f"checkpoint {path}: {_record_label('weeks', i)}")
        for i, r in enumerate(saved["weeks"])
    ]


def saved_evaluations(
    path: str | os.PathLike, saved: dict[str, Any], key: str = "evaluations"
) -> list[EvalRecord]:
    """The evaluation records of a checkpoint, or with ``key="validations"`` its validation
    records (none in one written before either); a KPI added since takes its default."""
    return [
        EvalRecord.from_stored(r, f"checkpoint {path}: {_record_label(key, i)}")
        for i, r in enumerate(saved.get(key, []))
    ]


def use_selected_network(path: str | os.PathLike, saved: dict[str, Any], learner) -> None:
    """Make a restored learner act with the network its run chose on the validation weeks,
    where the checkpoint holds one (its training state stays the last week's)."""
    selected = saved.get("selected")
    if selected is None:
        return
    check_finite_weights(path, "selected", selected["network"])
    try:
        learner.network.load_state_dict(selected["network"])
    except (RuntimeError, KeyError) as error:
        raise SavmarlError(
            f"checkpoint {path}: its selected network does not fit ({error_cause(error)})"
        ) from None


def saved_observation(saved: dict[str, Any]) -> str:
    """The observation a checkpoint's network learnt from, which a policy playing it runs the
    env in (`savmarl.envs.rollout.policy_env_config`); checkpoints that do not record it had
    the study's."""
    observation = saved.get("observation", "study")
    check_choice("observation", observation, OBSERVATIONS)
    return observation


def network_copy(learner) -> dict[str, torch.Tensor]:
    """A copy of the learner's acting network's weights, on the CPU."""
    return {name: tensor.detach().cpu().clone()
            for name, tensor in learner.network.state_dict().items()}  # fmt: skip


EPISODE_OPTIONS = ("episode_steps",)
"""Env options that set a training episode's length beside the learner's ``episode_hours``:
not learnt, yet a resume with another length would mix episodes of two lengths, so a
checkpoint records them and a resume compares them (their default: a checkpoint written
before them)."""


def run_meta(scenario: Scenario, env: EnvConfig) -> dict[str, Any]:
    """What a checkpoint records about the run besides its config: the scenario's name and
    content digest, the env options that change what is learnt and the episode's length."""
    return {
        "scenario": scenario.name,
        "scenario_sha256": scenario.content_digest(),
        **env_meta(env),
        **{name: getattr(env, name) for name in EPISODE_OPTIONS},
    }


def env_meta(config: EnvConfig) -> dict[str, Any]:
    """The env options a checkpoint records: every one that changes what is learnt
    (`EnvConfig.learnt`), so that an option added to the env is compared on resume without a
    word here. A checkpoint written before an option came does not hold it: it had the
    option's default (`check_compatible`)."""
    return config.learnt()


def check_compatible(
    path: Path, saved: dict[str, Any], config: LearnerConfig, meta: dict[str, Any]
) -> None:
    """A checkpoint resumes only the run that wrote it: same config, scenario and actions."""
    old = saved["config"]
    new = config.as_dict()
    check_saved_weeks(path, saved, config.weeks)
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            raise ConfigError(
                f"{key} (resuming {path})", new.get(key), f"{old.get(key)!r}, as when it was made"
            )
    defaults = EnvConfig.defaults()
    digest = meta.get("scenario_sha256")
    before = saved.get("scenario_sha256")
    # a checkpoint from before digests were recorded is checked by the scenario's name only
    if digest is not None and before is not None and before != digest:
        raise SavmarlError(
            f"checkpoint {path}: made on other scenario content (digest {before[:12]}, the "
            f"scenario {meta.get('scenario')!r} now has {digest[:12]}): the scenario changed "
            "since; restore it, or train into a new folder"
        )
    for key, value in meta.items():
        if key == "scenario_sha256":
            continue
        # an option a checkpoint does not record had its default when it was made
        before = saved.get(key, defaults.get(key))
        if before != value:
            name = key if key == "scenario" else f"env.{key}"
            raise ConfigError(
                f"{name} (resuming {path})", value, f"{before!r}, as when it was made (train "
                "into a new folder to change it)",
            )  # fmt: skip


def saved_config(path: str | os.PathLike, saved: dict[str, Any]) -> LearnerConfig:
    """A checkpoint's learner config, checked like any other (ranges and the memory budget),
    on the CPU; a bad one is one `SavmarlError` naming the file."""
    try:
        return LearnerConfig.from_dict({**saved["config"], "device": "cpu"})
    except ConfigError as error:
        raise SavmarlError(f"checkpoint {path}: config {error}") from None
    except TypeError as error:  # a field of the wrong kind the checks cannot compare
        raise SavmarlError(f"checkpoint {path}: config unreadable ({error_cause(error)})") from None


def load_trained(
    path: str | os.PathLike | None, algorithm: str, context_table: np.ndarray, scenario: Scenario
) -> tuple[Learner, str, str]:
    """The learner of ``algorithm``'s checkpoint at ``path``, ready to act, with the
    observation and the decision it learnt on: the one loader of every trained policy.

    The learner acts with the network its run chose on validation weeks where it chose one,
    its last otherwise. A checkpoint of another algorithm, of other sizes than the action
    table ``context_table``, or of another observation's width is one `ConfigError`.
    """
    if path is None:
        raise ConfigError(
            "checkpoint", None, f"a checkpoint path for policy {algorithm!r} (savmarl train)"
        )
    saved = load_checkpoint(path)
    config = saved_config(path, saved)
    if config.algorithm != algorithm:
        raise ConfigError(
            "checkpoint", str(path), f"a {algorithm} checkpoint, not {config.algorithm}"
        )
    n, width = context_table.shape
    if (saved["n_zones"], saved["n_actions"]) != (n, width):
        raise ConfigError(
            "checkpoint", str(path),
            f"a network for {n} zones x {width} actions, not {saved['n_zones']} x "
            f"{saved['n_actions']} (check --scenario, --actions and --k)",
        )  # fmt: skip
    observation = saved_observation(saved)
    # checkpoints from before the Box decisions were trained on "destination"
    decision = saved.get("decision", "destination")
    check_choice("decision", decision, DECISIONS)
    try:
        learner = make_learner(
            n, width, config, observation_size(n, observation), stay_actions(context_table),
            decision=decision, scenario=scenario,
        )  # fmt: skip
    except ConfigError as error:  # its network is beyond the memory budget
        raise SavmarlError(f"checkpoint {path}: config {error}") from None
    restore_learner(path, saved, learner)
    use_selected_network(path, saved, learner)
    learner.network.eval()
    return learner, observation, decision
