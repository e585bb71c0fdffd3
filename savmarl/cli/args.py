"""Every argument type and option the ``savmarl`` commands share, defined once.

A type raises `argparse.ArgumentTypeError`, which `Parser` prints as one line naming the
command and its ``--help`` (exit status 2).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import math
import os
import textwrap
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from savmarl.scenario import list_scenarios
from savmarl.vocabulary import MATCHINGS, PATIENCES, PROTOCOL_NAMES


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, naming the command and its --help.

    With ``options``, a function that adds the parser's options, they are added when the
    parser first parses or prints its help: options that take work to build (an experiment's,
    read from its dataclass's source) then cost nothing to the start-up of other commands.
    """

    def __init__(
        self,
        *args: Any,
        options: Callable[[argparse.ArgumentParser], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self._pending_options = options

    def _add_pending_options(self) -> None:
        if self._pending_options is not None:
            add, self._pending_options = self._pending_options, None
            add(self)

    def parse_known_args(
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self._add_pending_options()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self._add_pending_options()
        return super().format_usage()

    def format_help(self) -> str:
        self._add_pending_options()
        return super().format_help()

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def number_arg(
    low: float, *, above: bool = False, integer: bool = False, high: float = math.inf
) -> Callable[[str], float | int]:
    """An argparse type for a finite number >= low (> low with ``above``) and <= high."""
    upper = "" if math.isinf(high) else f" and <= {_number_text(high)}"
    kind = "an integer" if integer else "a number"
    what = f"{kind} {'>' if above else '>='} {_number_text(low)}{upper}"

    def parse(text: str) -> float | int:
        try:
            # int() refuses texts of more than 4300 digits with a ValueError too
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not math.isfinite(value) or value < low or (above and value == low) or value > high:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


MAX_OPTION_INT = 10**6
"""The largest weeks, seeds, workers or k an option takes: far beyond any run, and small
enough that no count derived from it overflows."""
MAX_WEEKS = 10_000
"""The most weeks a command simulates or trains: a run keeps every simulated hour's metrics in
memory (about 1.7 million hours at this limit), and 192 years is beyond any study."""
MAX_SEED = 2**32 - 1
"""The largest seed: numpy's legacy global seeding, which commands also do, stops here."""


def _number_text(value: float) -> str:
    """A bound as an error shows it: whole numbers in full (4294967295, not 4.29497e+09)."""
    if math.isfinite(value) and float(value).is_integer() and abs(value) < 1e16:
        return str(int(value))
    return f"{value:g}"


positive_int = number_arg(1, integer=True, high=MAX_OPTION_INT)
"""An integer in 1..10**6: weeks, seeds, workers, k."""
weeks_arg = number_arg(1, integer=True, high=MAX_WEEKS)
"""A number of weeks: an integer in 1..10000."""
seed_arg = number_arg(0, integer=True, high=MAX_SEED)
"""A seed: an integer in 0..2**32 - 1."""


def names_arg(choices: tuple[str, ...]) -> Callable[[str], tuple[str, ...]]:
    """An argparse type for a comma-separated list drawn from ``choices``."""

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(dict.fromkeys(part.strip() for part in text.split(",") if part.strip()))
        bad = [name for name in names if name not in choices]
        if not names or bad:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated list of {', '.join(choices)}, got {text!r}"
            )
        return names

    return parse


def scenario_arg(text: str) -> str:
    """A built-in scenario name or an existing path; it is loaded and validated later."""
    if text in list_scenarios() or os.path.exists(text):
        return text
    raise argparse.ArgumentTypeError(
        f"expected a built-in scenario ({', '.join(list_scenarios())}) or the path of a scenario "
        f"folder, got {text!r}"
    )


def add_scenario_option(parser: argparse.ArgumentParser) -> None:
    """The ``--scenario NAME_OR_PATH`` option every running command takes."""
    parser.add_argument(
        "--scenario",
        default="atlanta21",
        type=scenario_arg,
        metavar="NAME_OR_PATH",
        help="a built-in scenario or a scenario folder (default atlanta21)",
    )


def add_settings_options(parser: argparse.ArgumentParser) -> None:
    """``--config FILE.toml`` and repeatable ``--set KEY=VALUE`` (docs/learners.md)."""
    parser.add_argument(
        "--config",
        metavar="FILE.toml",
        help="learner and env settings: a TOML file of [learner] and [env] tables, or a "
        "shipped one by name, e.g. study (docs/learners.md)",
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="one setting over the file's, e.g. learner.gamma=0.5 or env.observation=study "
        "(repeatable)",
    )


def add_json_option(parser: argparse.ArgumentParser, what: str = "print machine-readable JSON"):
    """The ``--json`` flag of the commands that print a report."""
    parser.add_argument("--json", action="store_true", help=what)


# ====================================================================== options from dataclasses
def field_docs(cls: type) -> dict[str, str]:
    """Each field's docstring (the string literal after it), from ``cls`` and its bases."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = _class_body(klass)
        for statement, following in zip(body, body[1:], strict=False):
            docstring = (
                isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)
            )
            if isinstance(statement, ast.AnnAssign) and docstring:
                docs[statement.target.id] = " ".join(following.value.value.split())
    return docs


def _class_body(klass: type) -> list[ast.stmt]:
    """The statements of a class's body, as written in its source file."""
    path = inspect.getsourcefile(klass)
    if path and klass.__qualname__ == klass.__name__:  # a module-level class: found by name
        for node in _module_tree(path).body:
            if isinstance(node, ast.ClassDef) and node.name == klass.__name__:
                return node.body
    return ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body


@functools.cache
def _module_tree(path: str) -> ast.Module:
    # one parse per file: inspect.getsource tokenises a file again for each class, and the
    # experiments' options read five classes (a quarter of the command's start-up)
    with open(path, encoding="utf-8") as handle:
        return ast.parse(handle.read(), path)


def _help_text(doc: str, default: Any = None) -> str:
    text = doc[:1].lower() + doc[1:].rstrip(".")
    if default is not None and not isinstance(default, bool):
        shown = ",".join(default) if isinstance(default, tuple) else default
        text = f"{text} (default {shown})" if text else f"default {shown}"
    return text.replace("%", "%%")  # argparse formats help with %


def add_dataclass_options(
    parser: argparse.ArgumentParser,
    cls: type,
    types: dict[str, Callable[[str], Any]] | None = None,
) -> None:
    """One option per field of the dataclass ``cls``: ``--field-name``, documented by the field.

    The option's type follows the annotation (``int``: an integer >= 1; ``float``: a finite
    number; ``tuple[str, ...]``: a comma-separated list, drawn from ``metadata["choices"]``
    where the field has them; ``bool``: a flag that flips the default), unless ``types`` names
    another. A field without a default is a required option. Every other option defaults to
    None, so `dataclass_values` can tell what was given from what was not.
    """
    types = types or {}
    docs = field_docs(cls)
    for field in dataclasses.fields(cls):
        name = field.name
        annotation = str(field.type)
        missing = dataclasses.MISSING
        required = field.default is missing and field.default_factory is missing
        default = None if required else field.default
        doc = docs.get(name, "")
        choices = field.metadata.get("choices")
        metavar = field.metadata.get("metavar")
        if annotation == "bool":
            flag = f"--no-{name}" if default else f"--{name}"
            parser.add_argument(
                flag.replace("_", "-"), dest=name, action="store_const", const=not default,
                default=None, help=_help_text(f"no {doc[:1].lower()}{doc[1:]}" if default else doc),
            )  # fmt: skip
            continue
        if annotation.startswith("tuple"):
            kind = names_arg(tuple(choices)) if choices else _list_arg
            metavar = metavar or "LIST"
            choices = None
        elif annotation.startswith("int"):
            kind = positive_int
            metavar = metavar or "N"
        elif annotation.startswith("float"):
            kind = number_arg(-math.inf)
        else:
            kind = str
        kind = types.get(name, kind)
        if choices is None:
            metavar = metavar or name.upper()
        if field.metadata.get("append"):  # a repeatable option, one value each time
            parser.add_argument(
                f"--{name}".replace("_", "-"), dest=name, action="append", default=None,
                metavar=metavar, help=_help_text(doc),
            )  # fmt: skip
            continue
        parser.add_argument(
            f"--{name}".replace("_", "-"), dest=name, type=kind, required=required,
            default=None, choices=choices, metavar=metavar,
            help=_help_text(doc, default),
        )  # fmt: skip


def dataclass_values(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The options of `add_dataclass_options` that were given on the command line."""
    values = {f.name: getattr(args, f.name, None) for f in dataclasses.fields(cls)}
    # a repeatable option's list becomes the tuple the field holds
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    return {name: value for name, value in values.items() if value is not None}


def _list_arg(text: str) -> tuple[str, ...]:
    parts = tuple(part.strip() for part in text.split(",") if part.strip())
    if not parts:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    return parts


# ====================================================================== the decision step
MINUTES_PER_HOUR = 60
STEP_MINUTES = tuple(m for m in range(1, MINUTES_PER_HOUR + 1) if MINUTES_PER_HOUR % m == 0)
"""The step lengths an env takes: the whole minutes that divide an hour."""
MAX_EPISODE_STEPS = 10_000 * 7 * 24 * MINUTES_PER_HOUR
"""The most steps an episode takes: the most weeks a command simulates, in one-minute steps."""
STEP_OPTIONS = ("step_minutes", "episode_steps", "matching", "patience")
"""The env options of `add_step_options`, by their `EnvConfig` names."""


def step_minutes_arg(text: str) -> int:
    """An argparse type for a step length: whole minutes that divide 60."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value not in STEP_MINUTES:
        raise argparse.ArgumentTypeError(
            f"expected whole minutes that divide 60 ({', '.join(map(str, STEP_MINUTES))}), "
            f"got {text!r}"
        )
    return value


episode_steps_arg = number_arg(1, integer=True, high=MAX_EPISODE_STEPS)
"""Decision steps per episode: an integer in 1..MAX_EPISODE_STEPS."""


def add_step_options(parser: argparse.ArgumentParser, *, protocol: bool = True) -> None:
    """``--step-minutes``, ``--episode-steps``, ``--matching``, ``--patience`` and
    ``--protocol``: the env's clock and dynamics (docs/envs.md). Each is left None when not
    given, so a command's defaults stay the study's."""
    parser.add_argument(
        "--step-minutes",
        type=step_minutes_arg,
        metavar="MIN",
        help="minutes per decision step, a divisor of 60 (default 60)",
    )
    parser.add_argument(
        "--episode-steps",
        type=episode_steps_arg,
        metavar="N",
        help="decision steps per episode (default: a week of steps)",
    )
    parser.add_argument(
        "--matching",
        choices=MATCHINGS,
        help="nearest vehicle within the pick-up radius (default), or the client's zone only",
    )
    parser.add_argument(
        "--patience",
        choices=PATIENCES,
        help="clients wait up to the scenario's limit (default), or one step",
    )
    if protocol:
        parser.add_argument(
            "--protocol",
            choices=PROTOCOL_NAMES,
            help="a benchmark's protocol preset: rl4amod sets the city's start hour and step, "
            "20-step episodes, zone matching, one-step patience and the profit reward "
            "(an option above given against it is an error)",
        )


def step_values(args: argparse.Namespace) -> dict[str, Any]:
    """The env options of `add_step_options` given on the command line."""
    values = {name: getattr(args, name, None) for name in STEP_OPTIONS}
    return {name: value for name, value in values.items() if value is not None}


def run_env(args: argparse.Namespace, scenario: Any, base: Any) -> Any:
    """The `EnvConfig` of a command line: ``base`` with the step options given
    (`step_values`), under ``--protocol``'s preset for ``scenario`` where given (an option
    given against the preset is an error)."""
    from savmarl.policies.settings import protocol_env  # the envs: only when a run starts

    return protocol_env(getattr(args, "protocol", None), scenario, base, step_values(args))
