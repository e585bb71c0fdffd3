"""Learner and env settings from a TOML file and ``key=value`` overrides, checked one by one.

``savmarl train`` and every experiment take ``--config FILE.toml`` and repeatable
``--set key=value``. A key is ``learner.<field>`` (a field of `LearnerConfig`) or
``env.<field>`` (an option of `EnvConfig` a run does not set itself), or the bare field name
where only one of the two has it. A file holds ``[learner]`` and ``[env]`` tables, or bare keys
at the top level::

    [learner]
    gamma = 0.5
    hidden = [256, 256]

    [env]
    observation = "study"
    reward = "paper"

A ``--set`` value is read as a TOML value (``0.5``, ``true``, ``[64, 64]``, ``"study"``), and
as a plain string where it is not one (``env.observation=study``). Every key and value is
checked on its own, so an error names its file or ``--set``, the key, the value and what was
expected. No torch here: the commands list their options without it.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from savmarl.envs.core import EnvConfig
from savmarl.errors import ConfigError, SavmarlError, short_text
from savmarl.io import parse_toml, read_bounded
from savmarl.policies.config import ADDED_LATER, LearnerConfig

LEARNING_ENV = EnvConfig(observation="extended", reward="cost_per_vehicle")
"""The env a learner trains on unless told otherwise: the extended observation (the clock,
queues and counts) and the hour's dollars per vehicle as the reward. `EnvConfig()` itself, the
study's observation and reward, is the study-faithful env (docs/learners.md)."""
RUN_OWNED_ENV = ("episode_hours", "mask_mode", "render_mode")
"""Env options a training or experiment run sets itself; not settings."""


def protocol_env(
    name: str | None, scenario: Any, base: EnvConfig, explicit: Mapping[str, Any]
) -> EnvConfig:
    """``base`` with the options a user gave (``explicit``), under protocol preset ``name``.

    ``base`` holds a command's own defaults (`LEARNING_ENV`'s reward, say): the preset's
    options replace them. An option given in ``explicit`` must agree with the preset
    (`savmarl.envs.protocols.apply_protocol`). ``name=None``: ``base`` with ``explicit``.
    """
    if name is None:
        return EnvConfig.build(base, **explicit)
    from savmarl.envs.protocols import apply_protocol, protocol_options

    preset = protocol_options(name, scenario)
    kept = {option: v for option, v in base.changed().items() if option not in preset}
    return apply_protocol(name, scenario, EnvConfig.build(None, **kept), explicit)


LEARNER_KEYS = tuple(f.name for f in dataclasses.fields(LearnerConfig))
ENV_KEYS = tuple(name for name in EnvConfig.fields() if name not in RUN_OWNED_ENV)
SECTIONS = {"learner": LEARNER_KEYS, "env": ENV_KEYS}


def _types(cls: type) -> dict[str, str]:
    # the annotations are strings under postponed evaluation
    return {f.name: str(f.type) for f in dataclasses.fields(cls)}


TYPES = {"learner": _types(LearnerConfig), "env": _types(EnvConfig)}


@dataclass(frozen=True)
class Settings:
    """Checked overrides of `LearnerConfig` fields and `EnvConfig` options, in the order given
    (a later setting of a key replaces an earlier one)."""

    learner: tuple[tuple[str, Any], ...] = ()
    env: tuple[tuple[str, Any], ...] = ()

    def learner_values(self) -> dict[str, Any]:
        """The learner overrides as a dict."""
        return dict(self.learner)

    def env_values(self) -> dict[str, Any]:
        """The env overrides as a dict."""
        return dict(self.env)

    def learner_config(self, **base: Any) -> LearnerConfig:
        """A `LearnerConfig` of ``base`` fields with these settings over them."""
        return LearnerConfig(**{**base, **self.learner_values()})

    def env_config(self, base: EnvConfig | None = None, **options: Any) -> EnvConfig:
        """``base`` with ``options`` set, then these settings over them."""
        return EnvConfig.build(base, **{**options, **self.env_values()})

    def without(self, *learner_keys: str) -> Settings:
        """These settings less some learner keys."""
        return Settings(tuple((k, v) for k, v in self.learner if k not in learner_keys), self.env)

    def merged(self, other: Settings) -> Settings:
        """These settings with ``other``'s over them."""
        learner = {**self.learner_values(), **other.learner_values()}
        env = {**self.env_values(), **other.env_values()}
        return Settings(tuple(learner.items()), tuple(env.items()))

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """``{"learner": {...}, "env": {...}}``, JSON-ready (tuples as lists)."""
        plain = lambda v: list(v) if isinstance(v, tuple) else v  # noqa: E731
        return {
            "learner": {k: plain(v) for k, v in self.learner},
            "env": {k: plain(v) for k, v in self.env},
        }


LEARNING_LEARNER = Settings(learner=(("validation_weeks", 5),))
"""The learner settings the commands train with unless told otherwise (`savmarl train` and the
experiments' training runs): each evaluation also plays 5 validation weeks and the run reports,
and acts with, the network they chose (docs/learners.md). `LearnerConfig()` itself, and so the
library's `train`, keeps ``validation_weeks=0``: the last network, as the study reported."""


def without_added_defaults(settings: Settings) -> Settings:
    """``settings`` less the learner settings of fields that came later (`ADDED_LATER`) at
    their old defaults: a run that sets ``validation_weeks=0`` is the run made before the field
    came, and keeps that run's id."""
    kept = tuple(
        (k, v) for k, v in settings.learner if not (k in ADDED_LATER and v == ADDED_LATER[k])
    )
    return Settings(kept, settings.env)


def resolve_key(key: str, source: str) -> tuple[str, str]:
    """(section, field) of a setting key; an unknown or ambiguous key is a `ConfigError`."""
    if "." in key:
        section, _, name = key.partition(".")
        if section in SECTIONS and name in SECTIONS[section]:
            return section, name
        if section == "env" and name in RUN_OWNED_ENV:
            raise ConfigError(f"{source}: key", key, "no run-owned env option (the run sets it)")
    else:
        found = [section for section, names in SECTIONS.items() if key in names]
        if len(found) == 1:
            return found[0], key
        if len(found) > 1:
            choices = " or ".join(f"{s}.{key}" for s in found)
            raise ConfigError(f"{source}: key", key, f"one of {choices} (the bare name is both)")
    raise ConfigError(
        f"{source}: key",
        key,
        "learner.<field> or env.<option> (learner: "
        f"{', '.join(LEARNER_KEYS)}; env: {', '.join(ENV_KEYS)})",
    )


def coerce(section: str, name: str, value: Any, source: str) -> Any:
    """``value`` as the field's type, then checked by the config class alone."""
    annotation = TYPES[section][name]
    where = f"{source}: {section}.{name}"
    is_int = isinstance(value, int) and not isinstance(value, bool)
    if annotation == "bool":
        ok = isinstance(value, bool)
        expected = "true or false"
    elif annotation == "int":
        ok = is_int
        expected = "an integer"
    elif annotation == "float":
        ok = is_int or isinstance(value, float)
        value = float(value) if ok else value
        expected = "a number"
    elif annotation.startswith("tuple"):
        items = [value] if is_int else value
        ok = isinstance(items, list | tuple) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in items
        )
        value = tuple(items) if ok else value
        expected = "a list of integers such as [120, 120]"
    else:
        ok = isinstance(value, str)
        expected = "a string"
    if not ok:
        raise ConfigError(where, value, expected)
    try:
        if section == "learner":
            LearnerConfig(**{name: value})
        else:
            EnvConfig(**{name: value})
    except ConfigError as error:
        raise ConfigError(where, value, error.expected) from None
    return value


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value, or the text itself where it is not one."""
    try:
        return parse_toml(f"value = {text}", f"--set value {short_text(text)}")["value"]
    except tomllib.TOMLDecodeError:
        return text


SHIPPED = Path(__file__).resolve().parent / "configs"
"""Configurations shipped with savmarl, read by name: ``--config study`` (the study-faithful
arm) and the tuned settings ``--config atlanta21-dqn`` and the like (docs/learners.md)."""


def shipped_configs() -> list[str]:
    """The names ``--config`` reads from `SHIPPED`."""
    return sorted(path.stem for path in SHIPPED.glob("*.toml"))


BEST_PREFIX = "best-"
"""``best-ALGORITHM`` names the shipped configuration of an algorithm's best verified way to
learn (docs/learners.md): ``savmarl train ALGORITHM`` reads it where no ``--config`` is given."""


def best_config(algorithm: str) -> str | None:
    """The shipped configuration ``savmarl train algorithm`` starts from when given no
    ``--config`` (None where none is shipped: the `LearnerConfig` defaults)."""
    name = f"{BEST_PREFIX}{algorithm}"
    return name if name in shipped_configs() else None


def config_path(config: str | Path) -> Path:
    """The file of ``--config``: the path where it exists, else the shipped configuration of
    that name (a name never shadows a file of the user's)."""
    path = Path(config)
    if not path.exists() and str(config) in shipped_configs():
        return SHIPPED / f"{config}.toml"
    return path


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's table; a missing or malformed file is one `SavmarlError`."""
    path = Path(path)
    try:
        return parse_toml(read_bounded(path, "--config").decode("utf-8"), f"--config {path}")
    except FileNotFoundError:
        raise SavmarlError(
            f"--config {path}: no such file, nor a shipped configuration "
            f"({', '.join(shipped_configs())})"
        ) from None
    except IsADirectoryError:
        raise SavmarlError(f"--config {path}: a folder, not a TOML file") from None
    except OSError as error:
        raise SavmarlError(f"--config {path}: {error.strerror or error}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SavmarlError(f"--config {path}: not valid TOML ({error})") from None


def _file_items(table: Mapping[str, Any]) -> Iterable[tuple[str, Any]]:
    for key, value in table.items():
        if key in SECTIONS and isinstance(value, dict):
            for name, inner in value.items():
                yield f"{key}.{name}", inner
        else:
            yield key, value


def read_settings(config: str | Path | None = None, sets: Iterable[str] = ()) -> Settings:
    """The settings of the TOML file ``config`` (if any), then of each ``key=value``."""
    items: list[tuple[str, str, Any]] = []
    if config is not None:
        items += [(str(config), k, v) for k, v in _file_items(read_toml(config_path(config)))]
    for text in sets:
        key, equals, value = str(text).partition("=")
        # a value with a newline or a control character is shown quoted: the error is one line
        source = f"--set {text if str(text).isprintable() else repr(text)}"
        if not equals or not key.strip():
            raise ConfigError("--set", text, "key=value, such as learner.gamma=0.5")
        items.append((source, key.strip(), parse_value(value.strip())))
    learner: dict[str, Any] = {}
    env: dict[str, Any] = {}
    for source, key, value in items:
        section, name = resolve_key(key, source)
        (learner if section == "learner" else env)[name] = coerce(section, name, value, source)
    return Settings(tuple(learner.items()), tuple(env.items()))


def settings_toml(settings: Settings) -> str:
    """``settings`` as a TOML text that `read_settings` reads back (for tuned configs)."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, tuple | list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines: list[str] = []
    for section, pairs in (("learner", settings.learner), ("env", settings.env)):
        if pairs:
            lines.append(f"[{section}]")
            lines += [f"{k} = {value(v)}" for k, v in pairs]
            lines.append("")
    return "\n".join(lines)
