"""Error types raised by savmarl."""

from __future__ import annotations

from typing import Any


def short(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters for an error message."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def short_text(text: str, limit: int = 160) -> str:
    """``text`` cut to ``limit`` characters for a one-line message."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def error_cause(error: Exception, default: str | None = None) -> str:
    """The first line of an error's message, cut for a one-line message (``default``, or the
    error's type, where it has none)."""
    text = str(error).strip()
    cause = text.splitlines()[0] if text else default or type(error).__name__
    return short_text(cause)


class SavmarlError(Exception):
    """Base class of every error savmarl raises on purpose."""


class ScenarioError(SavmarlError, ValueError):
    """A scenario (in memory or on disk) is invalid.

    The message names where the problem is (``source``: a file, or ``"scenario"``), the
    ``field``, the ``row`` where relevant, the offending ``value`` and what was ``expected``.
    """

    def __init__(
        self,
        field: str,
        value: Any,
        expected: str,
        *,
        source: str = "scenario",
        row: int | tuple[int, ...] | None = None,
    ) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        self.source = source
        self.row = row
        self._args = (field, value, expected, source, row)
        where = f"{source}: field '{field}'"
        if row is not None:
            where += f" at row {row}"
        super().__init__(f"{where}: got {short(value)}, expected {expected}")

    def __reduce__(self):  # so the error crosses process boundaries (pools, Ray) intact
        field, value, expected, source, row = self._args
        return _rebuild_scenario_error, (field, value, expected, source, row)


def _rebuild_scenario_error(field, value, expected, source, row) -> ScenarioError:
    return ScenarioError(field, value, expected, source=source, row=row)


class ConfigError(SavmarlError, ValueError):
    """A run configuration or command-line value is invalid."""

    def __init__(self, field: str, value: Any, expected: str) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(f"{field}: got {short(value)}, expected {expected}")

    def __reduce__(self):  # so the error crosses process boundaries (pools, Ray) intact
        return ConfigError, (self.field, self.value, self.expected)
