"""The one module that reads YAML. Safe loading only; errors name the file and the line.

The loader is PyYAML's safe loader with four changes, each against a way a small file
could do harm or be misread:

* **Size budget.** A file is read only up to :data:`MAX_FILE_BYTES`. Aliases let a few hundred bytes describe a document of a billion
  nodes (the "billion laughs"): PyYAML builds it shared, but anything that walks it
  (``str()``, a dump) expands it. The composer counts every node as if aliases were
  expanded and refuses a document above :data:`MAX_EXPANDED_NODES`; an alias to an
  enclosing node (a recursive document) is refused too.
* **Depth limit.** The composer recurses per nesting level; 5000 levels of ``[[[...]]]``
  would end in a ``RecursionError``. Nesting deeper than :data:`MAX_DEPTH` is refused.
* **Duplicate keys** are refused, naming the key and both lines (PyYAML keeps the last).
* **YAML 1.2's scalars.** PyYAML resolves plain scalars by YAML 1.1, which misreads what a
  motion file holds: ``1e5`` and ``1.5e3`` as strings, a contacts row ``000011111111`` as
  the octal 19173961, ``1:30`` as 90, ``on``/``off``/``yes``/``no`` as booleans, a date as
  a timestamp. This loader resolves booleans, integers and floats by YAML 1.2's core schema
  (``true``/``false``; decimal integers, leading zeros kept decimal, ``0x``/``0o``; floats
  with an optional dot and exponent, ``.inf``, ``.nan``), with ``_`` allowed between digits
  as before.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.events import AliasEvent
from yaml.nodes import MappingNode, Node, SequenceNode

from jumpcli.errors import InputError

# A motion or sweep file has a few hundred nodes; the budget leaves a hundredfold margin.
MAX_EXPANDED_NODES: int = 50_000
# The deepest bundled file nests 4 levels (terrain.platforms[].x).
MAX_DEPTH: int = 64
# The largest bundled file (the generalisation sweep, 61 motions written in place) is 10.6 KB; a sweep's
# thousands of cases come from its vary lists. 1 MiB reads and composes in about a second; a 60 MB
# description took 46 s and a list of 3 million numbers 3 minutes before the node budget refused it.
MAX_FILE_BYTES: int = 1024 * 1024

# YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1032-tag-resolution), plus "_" between digits as PyYAML
# allowed (1_000).
_BOOL_12 = re.compile(r"^(true|True|TRUE|false|False|FALSE)$")
_INT_12 = re.compile(r"^([-+]?[0-9][0-9_]*|0o[0-7_]+|0x[0-9a-fA-F_]+)$")
_FLOAT_12 = re.compile(r"^([-+]?(\.[0-9][0-9_]*|[0-9][0-9_]*(\.[0-9_]*)?)([eE][-+]?[0-9]+)?"
                       r"|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN))$")
_RESOLVED_BY_12 = ("tag:yaml.org,2002:bool", "tag:yaml.org,2002:int", "tag:yaml.org,2002:float",
                   "tag:yaml.org,2002:timestamp")


def _resolvers_12() -> dict[str | None, list[tuple[str, re.Pattern]]]:
    """PyYAML's implicit resolver table with its YAML 1.1 bool, int, float and timestamp rows replaced by
    YAML 1.2's core schema (a new table: yaml.SafeLoader's stays as it is)."""
    table = {k: [(tag, rx) for tag, rx in v if tag not in _RESOLVED_BY_12]
             for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    for tag, rx, first in (("tag:yaml.org,2002:bool", _BOOL_12, "tTfF"),
                           ("tag:yaml.org,2002:int", _INT_12, "-+0123456789"),
                           ("tag:yaml.org,2002:float", _FLOAT_12, "-+.0123456789")):
        for ch in first:
            table.setdefault(ch, []).append((tag, rx))
    return table


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with a size budget, a depth limit, no duplicate keys, YAML 1.2 scalars."""

    yaml_implicit_resolvers = _resolvers_12()

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._expanded: dict[int, int] = {}   # id(node) -> its node count with aliases expanded
        self._open_anchors: set[str] = set()  # anchors of the nodes being composed (enclosing ones)
        self._depth = 0
        self._composed = 0                    # nodes composed so far, aliases not expanded

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            if event.anchor in self._open_anchors:
                raise ComposerError(None, None, f"*{event.anchor} refers to an enclosing node (a recursive "
                                                f"document)", event.start_mark)
            return super().compose_node(parent, index)
        self._composed += 1
        if self._composed > MAX_EXPANDED_NODES:   # counted as they come: a long list is refused before it is built
            raise ComposerError(None, None, f"has more than {MAX_EXPANDED_NODES} nodes", event.start_mark)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
        anchor = event.anchor
        if anchor is not None:
            self._open_anchors.add(anchor)
        node = super().compose_node(parent, index)
        self._open_anchors.discard(anchor)
        self._depth -= 1
        if isinstance(node, SequenceNode):
            children: list[Node] = list(node.value)
        elif isinstance(node, MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = []
        # An alias child counts with the whole size of the node it repeats.
        size = 1 + sum(self._expanded.get(id(c), 1) for c in children)
        if size > MAX_EXPANDED_NODES:
            raise ComposerError(None, None, f"expands to more than {MAX_EXPANDED_NODES} nodes (aliases repeat "
                                            f"too much)", node.start_mark)
        self._expanded[id(node)] = size
        return node

    def construct_mapping(self, node: Node, deep: bool = False) -> dict:
        if isinstance(node, MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue          # `<<: *base` overrides by design
                key = self.construct_object(key_node, deep=True)
                try:
                    line = first.get(key)
                except TypeError:     # an unhashable key: the base constructor words the error
                    break
                if line is not None:
                    raise ConstructorError(None, None, f"duplicate key {key!r} (first on line {line}, again on "
                                                       f"line {key_node.start_mark.line + 1})", key_node.start_mark)
                first[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: Node) -> int:
        """YAML 1.2: a leading zero is decimal (PyYAML reads it as octal), ``0o`` is octal, ``0x`` hex."""
        text = str(self.construct_scalar(node)).replace("_", "")
        if text.startswith(("0x", "0o")):
            return int(text[2:], 16 if text[1] == "x" else 8)
        return int(text, 10)


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)


def read_yaml(path: Path) -> tuple[Any, str]:
    """Read ``path`` with :func:`parse_yaml`; return (data, raw text).

    Raises:
        InputError: the file is missing, unreadable, not UTF-8, or not valid YAML.
    """
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)     # never more: a device or a huge file is refused as fast
        if len(raw) > MAX_FILE_BYTES:
            raise InputError(f"{path}: larger than {MAX_FILE_BYTES // 1024} KiB, the most a motion, sweep or robot "
                             f"file may be")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: a folder, not a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    return parse_yaml(text, str(path)), text


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML ``text`` safely (see the module docstring); ``source`` names it in error messages."""
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise InputError(f"{source}:{where} malformed YAML: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{source}: malformed YAML: {exc}") from None
    except RecursionError:    # a safety net: MAX_DEPTH stops nesting well before this
        raise InputError(f"{source}: malformed YAML: nested too deeply") from None
    finally:
        loader.dispose()


def dump_yaml(data: Any) -> str:
    """YAML text of plain data (used to write modified motion files for sweeps)."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
