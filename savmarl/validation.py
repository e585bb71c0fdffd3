"""The checks every option and field shares: an integer, a finite number, one of some choices.

Each raises one error naming the field, the value and what was expected; ``error`` picks the
error type (`ConfigError` for options, `ScenarioError` or a caller's own for data), so these
checks serve configs, scenarios and command-line values alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import numpy as np

from savmarl.errors import ConfigError

T = TypeVar("T")
ErrorFactory = Callable[[str, Any, str], Exception]


def is_integer(value: Any) -> bool:
    """An ``int`` or numpy integer, but not a ``bool`` (which Python counts as an int)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_number(value: Any) -> bool:
    """An integer (as `is_integer`) or a Python or numpy float."""
    return is_integer(value) or isinstance(value, (float, np.floating))


def integer_expectation(low: int | None = None, high: int | None = None) -> str:
    """How an integer range reads in an error: "an integer >= 1", "an integer in 0..167"."""
    if low is not None and high is not None:
        return f"an integer in {low}..{high}"
    if low is not None:
        return f"an integer >= {low}"
    if high is not None:
        return f"an integer <= {high}"
    return "an integer"


def check_integer(
    name: str,
    value: Any,
    low: int | None = None,
    high: int | None = None,
    *,
    error: ErrorFactory = ConfigError,
    expected: str | None = None,
) -> int:
    """``value`` as an ``int`` if it is an integer in ``low..high`` (either end open if None)."""
    if (
        not is_integer(value)
        or (low is not None and value < low)
        or (high is not None and value > high)
    ):
        raise error(name, value, expected or integer_expectation(low, high))
    return int(value)


def check_number(
    name: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    open_low: bool = False,
    open_high: bool = False,
    error: ErrorFactory = ConfigError,
) -> float:
    """``value`` as a ``float`` if it is a finite number within the given bounds.

    Unbounded sides are left out of the message: "a number > 0", "a number in [0.0, 1.0]".
    """
    if not is_number(value) or not math.isfinite(value):
        raise error(name, value, "a finite number")
    below = value < low or (open_low and value == low)
    above = value > high or (open_high and value == high)
    if below or above:
        raise error(name, value, number_expectation(low, high, open_low, open_high))
    return float(value)


def number_expectation(
    low: float = -math.inf, high: float = math.inf, open_low: bool = False, open_high: bool = False
) -> str:
    """How a number range reads in an error."""
    if math.isinf(low) and math.isinf(high):
        return "a finite number"
    if math.isinf(high):
        return f"a number {'>' if open_low else '>='} {low:g}"
    if math.isinf(low):
        return f"a number {'<' if open_high else '<='} {high:g}"
    return f"a number in {'(' if open_low else '['}{low}, {high}{')' if open_high else ']'}"


def check_choice(
    name: str, value: Any, choices: Iterable[T], *, error: ErrorFactory = ConfigError
) -> T:
    """``value`` if it is one of ``choices``; the error lists them."""
    options = tuple(choices)
    try:
        known = value in options
    except TypeError:  # an unhashable value compared against a set-like
        known = False
    if not known:
        raise error(name, value, f"one of {options}")
    return value


def check_flag(name: str, value: Any, *, error: ErrorFactory = ConfigError) -> bool:
    """``value`` if it is ``True`` or ``False`` (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise error(name, value, "True or False")
    return value


# --- the memory budget and the limits derived from it -----------------------------------

MEMORY_BUDGET_VARIABLE = "SAVMARL_MEMORY_BUDGET"
"""The environment variable that sets the memory budget, in bytes (``4e9``, ``8GB``, ``512MB``)."""
DEFAULT_MEMORY_BUDGET = 4 * 10**9
"""Bytes one array, network, buffer or file savmarl allocates may take unless told otherwise:
sizes declared by a config, checkpoint or scenario are checked against it before allocating."""
MAX_SEED = 2**32 - 1
"""The largest seed numpy's legacy seeding takes."""
MAX_STEPS = 2**53
"""The largest step count a config may name: exact as a float, well inside int64."""
_UNITS = {"": 1, "B": 1, "KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12,
          "KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}  # fmt: skip


def memory_budget() -> int:
    """The memory budget in bytes: `MEMORY_BUDGET_VARIABLE` where it is set, else the default.

    A value that is not a positive size is a `ConfigError` naming the variable."""
    import os
    import re

    text = os.environ.get(MEMORY_BUDGET_VARIABLE)
    if text is None or not text.strip():
        return DEFAULT_MEMORY_BUDGET
    found = re.fullmatch(r"\s*(\d+(?:\.\d+)?(?:[eE]\d{1,2})?)\s*([A-Za-z]*)\s*", text)
    unit = found and _UNITS.get(found.group(2).upper())
    if not found or unit is None or not 1e5 <= float(found.group(1)) * unit <= 1e15:
        raise ConfigError(
            MEMORY_BUDGET_VARIABLE, text, "a size from 100KB to 1PB, such as 4e9, 8GB or 512MiB"
        )
    return int(float(found.group(1)) * unit)


def check_memory(
    name: str, value: Any, nbytes: float, what: str, *, error: ErrorFactory = ConfigError
) -> None:
    """Refuse ``value`` of field ``name`` where what it asks for (``what``, ``nbytes``) is over
    the memory budget, before anything of that size is allocated."""
    budget = memory_budget()
    if nbytes > budget:
        raise error(
            name,
            value,
            f"a size whose {what} fits the memory budget ({nbytes:.3g} bytes asked, "
            f"{budget:.3g} allowed; set {MEMORY_BUDGET_VARIABLE} to change it)",
        )
