"""Reading the fields of a YAML file into checked values: one line naming the file, the dotted field and the
problem on a bad one (motion files, sweeps and robot files share it)."""

from __future__ import annotations

import difflib
import math
from typing import Any

from jumpcli.errors import InputError

__all__ = ["FieldChecker", "kind"]


class FieldChecker:
    """Reads one mapping of a file (a motion, a sweep, a robot file), naming the file and the dotted field in errors."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field_name: str, problem: str) -> InputError:
        return InputError(f"{self.source}: {field_name}: {problem}")

    def mapping(self, value: Any, field_name: str, allowed: tuple[str, ...]) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.fail(field_name or "<top level>", f"expected a mapping, got {kind(value)}")
        for key in value:
            if not isinstance(key, str) or key not in allowed:
                near = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
                hint = f" (did you mean '{near[0]}'?)" if near else f" (known: {', '.join(allowed)})"
                where = f"{field_name}.{key}" if field_name else str(key)
                raise self.fail(where, f"unknown key{hint}")
        return value

    def number(self, value: Any, field_name: str, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, unit: str = "") -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = ""
            if isinstance(value, str) and value.strip():
                hint = f" (write the number alone{', in ' + unit if unit else ''})"
            raise self.fail(field_name, f"expected a number, got {kind(value)}{hint}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(field_name, f"must be finite, got {value}")
        if lo is not None and (x <= lo if lo_open else x < lo):
            raise self.fail(field_name, f"must be {'>' if lo_open else '>='} {lo:g}{' ' + unit if unit else ''}, got {x:g}")
        if hi is not None and x > hi:
            raise self.fail(field_name, f"must be <= {hi:g}{' ' + unit if unit else ''}, got {x:g}")
        return x

    def integer(self, value: Any, field_name: str, *, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field_name, f"expected an integer, got {kind(value)}")
        if not lo <= value <= hi:
            raise self.fail(field_name, f"must be between {lo} and {hi}, got {value}")
        return int(value)

    def string(self, value: Any, field_name: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(field_name, f"expected a non-empty string, got {kind(value)}")
        return value.strip()

    def text(self, value: Any, field_name: str) -> str:
        """Free text (a description): absent is "", a number is kept as text, anything else is refused."""
        if value is None:
            return ""
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise self.fail(field_name, f"expected text, got {kind(value)}")

    def vector(self, value: Any, field_name: str, sizes: tuple[int, ...], unit: str = "",
               limit: float | None = None) -> tuple[float, ...]:
        """A list of one of ``sizes`` numbers, each finite and (``limit``) within [-limit, limit]."""
        if not isinstance(value, (list, tuple)) or len(value) not in sizes:
            want = " or ".join(str(s) for s in sizes)
            raise self.fail(field_name, f"expected a list of {want} numbers{' (' + unit + ')' if unit else ''}, got {kind(value)}")
        lo = None if limit is None else -limit
        return tuple(self.number(v, f"{field_name}[{i}]", lo=lo, hi=limit, unit=unit) for i, v in enumerate(value))

    def choice(self, value: Any, field_name: str, choices: tuple[str, ...]) -> str:
        if value not in choices:
            near = difflib.get_close_matches(str(value), choices, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else f" (expected one of {', '.join(choices)})"
            raise self.fail(field_name, f"unknown value {value!r}{hint}")
        return value

    def interval(self, value: Any, field_name: str) -> tuple[float, float]:
        lo, hi = self.vector(value, field_name, (2,), "m")
        if hi <= lo:
            raise self.fail(field_name, f"upper end must exceed lower end, got [{lo:g}, {hi:g}]")
        return lo, hi


def kind(value: Any) -> str:
    """How an error message names a value of the wrong kind."""
    if value is None:
        return "nothing"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, bool):
        return f"the boolean {value}"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"
