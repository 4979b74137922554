"""Reading a robot's MJCF as XML (no MuJoCo): includes expanded, asset files named by absolute path, and
the list of every file the compiled model depends on (:func:`mjcf_inputs`, the robot cache's key)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from jumpcli.errors import InputError

__all__ = ["mjcf_inputs", "read_mjcf"]

# MJCF elements whose ``file`` is relative to the compiler's directory of their kind.
_ASSET_DIRS: dict[str, str] = {"mesh": "meshdir", "skin": "meshdir", "hfield": "assetdir", "texture": "texturedir"}


def read_mjcf(path: Path, source: str, included: list[Path] | None = None) -> ET.Element:
    """The MJCF at ``path`` as a tree, comments kept (the stored scene documents itself), every
    ``<include>`` expanded in place (relative to the including file) and every asset ``file`` made
    absolute: the scene compiles from a string, where relative paths would mean nothing.

    ``included``, when given, gets every included file appended, in the order read.
    Raises InputError (naming ``source``, the robot file) on a file that cannot be read or parsed."""
    try:
        parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
        root = ET.fromstring(path.read_text(encoding="utf-8"), parser=parser)
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"{source}: mjcf: cannot read {path}: {exc}") from None
    _expand_includes(root, path.parent, source, 0, [] if included is None else included)
    compiler = root.find("compiler")
    dirs = {key: (path.parent / compiler.get(key, "")) if compiler is not None else path.parent
            for key in ("meshdir", "texturedir", "assetdir")}
    if compiler is not None and compiler.get("assetdir"):
        for key in ("meshdir", "texturedir"):
            if not compiler.get(key):
                dirs[key] = dirs["assetdir"]
    for tag, key in _ASSET_DIRS.items():
        for el in root.iter(tag):
            if el.get("file") and not Path(el.get("file")).is_absolute():
                el.set("file", str((dirs[key] / el.get("file")).resolve()))
    if compiler is not None:
        for key in ("meshdir", "texturedir", "assetdir"):
            compiler.attrib.pop(key, None)
    return root


def _expand_includes(node: ET.Element, here: Path, source: str, depth: int, included: list[Path]) -> None:
    if depth > 16:
        raise InputError(f"{source}: mjcf: includes nested more than 16 deep")
    for i, child in enumerate(list(node)):
        if child.tag == "include":
            target = here / child.get("file", "")
            try:
                inc = ET.fromstring(target.read_text(encoding="utf-8"),
                                    parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
            except (OSError, ET.ParseError) as exc:
                raise InputError(f"{source}: mjcf: cannot read the included {target}: {exc}") from None
            included.append(target)
            _expand_includes(inc, target.parent, source, depth + 1, included)
            node.remove(child)
            for k, grand in enumerate(list(inc)):
                node.insert(i + k, grand)
            return _expand_includes(node, here, source, depth, included)      # indices moved: scan again
        _expand_includes(child, here, source, depth, included)
    return None


def mjcf_inputs(path: Path, source: str) -> list[Path]:
    """Every file the model compiled from the MJCF at ``path`` is made of: the MJCF, the files it includes
    (recursively) and the asset files (meshes, skins, height fields, textures) they name."""
    included: list[Path] = []
    root = read_mjcf(path, source, included)
    assets = [Path(el.get("file", "")) for tag in _ASSET_DIRS for el in root.iter(tag) if el.get("file")]
    return [Path(path), *included, *assets]
