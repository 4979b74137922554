"""The one module that reads YAML. Safe loading only; errors name the file and the line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from jumpcli.errors import InputError


def read_yaml(path: Path) -> tuple[Any, str]:
    """Read ``path`` with ``yaml.safe_load``; return (data, raw text).

    Raises:
        InputError: the file is missing, unreadable, not UTF-8, or not valid YAML.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    return parse_yaml(text, str(path)), text


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML ``text`` safely; ``source`` names it in error messages."""
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise InputError(f"{source}:{where} malformed YAML: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{source}: malformed YAML: {exc}") from None


def dump_yaml(data: Any) -> str:
    """YAML text of plain data (used to write modified motion files for sweeps)."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
