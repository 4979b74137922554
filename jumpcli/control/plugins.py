"""Takeoff controllers from other packages: they plug in without editing jumpcli.

Wherever jumpcli takes a controller (``jumpcli track --controller``, ``jumpcli batch
--controllers``, a sweep file's ``controllers:``) it takes one string:

- a built-in name (:data:`jumpcli.run.track.CONTROLLERS`: ``vboc``, ``open-loop``, ``vboc-replan``);
- the name of an entry point in the group :data:`ENTRY_POINT_GROUP` (``jumpcli.controllers``)
  that an installed package declares (``[project.entry-points."jumpcli.controllers"]`` in its
  ``pyproject.toml``: ``pd-com = "pd_com_controller:PDComController"``);
- ``package.module:Name``: a module on the Python path and a name in it (dotted for an attribute
  of an attribute), no installation needed.

The interface is the built-in controllers' (:mod:`jumpcli.control.takeoff`): ``Name`` is a factory
(a class, usually) called with the :class:`jumpcli.plan.planner.Plan` once per rollout, returning an
object with ``reset()`` (called at the start of takeoff) and ``command(t_s, state) ->
ForceCommand`` (called every 2 ms control tick of the takeoff, ``t_s`` since its start, ``state``
a :class:`jumpcli.control.takeoff.TrackingState`). Flight and landing are jumpcli's own for every
controller (README, "Your own controller", says why).

A plugin's controller runs behind :class:`CheckedController`, which turns anything it raises,
and any command that is not a :class:`ForceCommand` of finite arrays of the right shapes, into a
:class:`jumpcli.errors.ControllerError` naming the controller, the tick and the problem: the
rollout then ends with status ``controller_failed`` (written and scored as a failed jump), and a
batch records the case as failed and goes on. Its tick time is measured as the built-ins' is
(the whole tick, this check included: a few microseconds).

This module imports no simulator or solver: the CLI checks names with it before anything heavy
is loaded (a plugin's own module is imported then, as it must be to check it).
"""

from __future__ import annotations

import difflib
import importlib
import re
from importlib import metadata
from typing import Any, Callable, Sequence

import numpy as np

from jumpcli.errors import ControllerError

__all__ = [
    "ENTRY_POINT_GROUP",
    "CheckedController",
    "PluginError",
    "check_command",
    "controller_entry_points",
    "controller_origin",
    "load_factory",
    "plugin_controller",
    "plugin_problem",
]

ENTRY_POINT_GROUP: str = "jumpcli.controllers"
# package.module:Name, each part a Python identifier; Name may be dotted (Outer.Inner).
_MODULE_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


class PluginError(LookupError):
    """A controller name that names nothing usable; the message is the problem, without a prefix
    (callers put the option or the file and field before it)."""


def controller_entry_points() -> dict[str, metadata.EntryPoint]:
    """The installed packages' controllers: entry points of :data:`ENTRY_POINT_GROUP` by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _unknown(name: str, builtin: Sequence[str], entry_points: dict[str, metadata.EntryPoint]) -> PluginError:
    known = [*builtin, *sorted(entry_points)]
    near = difflib.get_close_matches(name, known, n=1)
    if near:
        return PluginError(f"unknown controller {name!r} (did you mean '{near[0]}'?)")
    return PluginError(f"unknown controller {name!r}; known: {', '.join(known)}, or package.module:Name for a "
                       f"controller of your own")


def _resolve(obj: Any, attrs: str, where: str) -> Any:
    for attr in attrs.split("."):
        try:
            obj = getattr(obj, attr)
        except AttributeError:
            raise PluginError(f"{where}: has no attribute {attr!r}") from None
    return obj


def load_factory(name: str, builtin: Sequence[str] = (),
                 entry_points: dict[str, metadata.EntryPoint] | None = None) -> Callable[[Any], Any]:
    """The factory (``Plan -> Controller``) that the plugin controller ``name`` names.

    ``name``: ``package.module:Name`` (imported now), or the name of an entry point of
    :data:`ENTRY_POINT_GROUP` (``entry_points``; default the installed packages',
    :func:`controller_entry_points`). ``builtin`` only words the message of an unknown name.

    Raises:
        PluginError: no such entry point, a malformed path, a module that cannot be imported (its
            exception named), no such name in it, or a name that is not callable.
    """
    if ":" in name:
        if not _MODULE_PATH.match(name):
            raise PluginError(f"{name!r}: expected package.module:Name (Python identifiers joined by dots, "
                              f"one colon)")
        module_name, attrs = name.split(":")
        try:
            module = importlib.import_module(module_name)
        except Exception as exc:  # noqa: BLE001 - whatever the module raises, the name is unusable
            raise PluginError(f"{name}: cannot import {module_name!r} ({type(exc).__name__}: {exc})") from None
        factory = _resolve(module, attrs, f"{name}: module {module_name!r}")
    else:
        eps = controller_entry_points() if entry_points is None else entry_points
        if name not in eps:
            raise _unknown(name, builtin, eps)
        try:
            factory = eps[name].load()
        except Exception as exc:  # noqa: BLE001 - a broken installed plugin is the user's to fix, named
            raise PluginError(f"{name}: entry point {ENTRY_POINT_GROUP} {eps[name].value!r} cannot be loaded "
                              f"({type(exc).__name__}: {exc})") from None
    if not callable(factory):
        raise PluginError(f"{name}: is a {type(factory).__name__}, not a factory taking the plan (a class or "
                          f"function)")
    return factory


def plugin_problem(name: str, builtin: Sequence[str] = ()) -> str | None:
    """Why ``name`` names no usable plugin controller (:func:`load_factory`'s message), or None."""
    try:
        load_factory(name, builtin)
    except PluginError as exc:
        return str(exc)
    return None


def controller_origin(name: str, builtin: Sequence[str] = ()) -> dict[str, Any]:
    """Where the controller ``name`` comes from, for a results file's provenance.

    ``{"kind": "built-in"}``, or ``{"kind": "entry point" | "module", "target": "package.module:Name",
    "distribution": ..., "version": ...}`` (the installed distribution holding the module and its
    version, None when the module is not part of one, e.g. found on ``PYTHONPATH``).
    """
    if name in builtin:
        return {"kind": "built-in"}
    eps = controller_entry_points()
    if ":" not in name and name in eps:
        kind, target = "entry point", eps[name].value
    else:
        kind, target = "module", name
    top = target.split(":")[0].split(".")[0]
    dists = metadata.packages_distributions().get(top) or []
    dist = dists[0] if dists else None
    version = None
    if dist is not None:
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            dist = None
    return {"kind": kind, "target": target, "distribution": dist, "version": version}


_FLOAT = np.dtype(float)
# ForceCommand's arrays: name, shape.
_COMMAND_ARRAYS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("forces_world_n", (4, 3)), ("planned_forces_world_n", (4, 3)), ("error_state", (24,)))


def check_command(name: str, t_s: float, cmd: Any) -> Any:
    """``cmd`` if it is a usable :class:`jumpcli.control.takeoff.ForceCommand` (its arrays as float arrays).

    Usable: a ``ForceCommand`` whose ``forces_world_n`` and ``planned_forces_world_n`` are (4, 3)
    and ``error_state`` (24,), every entry finite; ``qp_status`` a string, ``qp_failed`` a bool,
    ``qp_iterations`` a whole number >= 0.

    Raises:
        ControllerError: naming the controller ``name``, the tick ``t_s`` and what is wrong.
    """
    from jumpcli.control.takeoff import ForceCommand

    where = f"controller {name}: command() at t = {t_s:.3f} s returned"
    if not isinstance(cmd, ForceCommand):
        raise ControllerError(f"{where} a {type(cmd).__name__}, expected a jumpcli.control.takeoff.ForceCommand")
    arrays = {}
    for field, shape in _COMMAND_ARRAYS:
        value = getattr(cmd, field)
        if type(value) is np.ndarray and value.dtype is _FLOAT:
            arr = value
        else:
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ControllerError(f"{where} {field} that is not an array of numbers "
                                      f"({type(value).__name__})") from None
        if arr.shape != shape:
            raise ControllerError(f"{where} {field} of shape {arr.shape}, expected {shape}")
        if not np.isfinite(arr).all():
            raise ControllerError(f"{where} non-finite {field} (NaN or infinity)")
        arrays[field] = arr
    if not isinstance(cmd.qp_status, str):
        raise ControllerError(f"{where} qp_status {cmd.qp_status!r}, expected a string")
    if not isinstance(cmd.qp_failed, (bool, np.bool_)):
        raise ControllerError(f"{where} qp_failed {cmd.qp_failed!r}, expected True or False")
    if isinstance(cmd.qp_iterations, bool) or not isinstance(cmd.qp_iterations, (int, np.integer)) \
            or cmd.qp_iterations < 0:
        raise ControllerError(f"{where} qp_iterations {cmd.qp_iterations!r}, expected a whole number >= 0")
    if all(arrays[f] is getattr(cmd, f) for f, _ in _COMMAND_ARRAYS):
        return cmd
    return ForceCommand(qp_status=cmd.qp_status, qp_failed=bool(cmd.qp_failed),
                        qp_iterations=int(cmd.qp_iterations), **arrays)


def _raised(name: str, call: str, exc: BaseException) -> ControllerError:
    return ControllerError(f"controller {name}: {call} raised {type(exc).__name__}: {exc}")


class CheckedController:
    """A plugin's controller, each call checked (see the module docstring); a :class:`jumpcli.control.takeoff.Controller`.

    ``reset()`` does not raise: a reset that failed fails the next ``command()`` (the first tick
    of takeoff), so that the failure ends the rollout like any other, recorded in it.
    """

    def __init__(self, name: str, inner: Any, plan: Any) -> None:
        for method in ("reset", "command"):
            if not callable(getattr(inner, method, None)):
                raise ControllerError(f"controller {name}: its factory returned a {type(inner).__name__}, "
                                      f"which has no {method}() method")
        self.name = name
        self.inner = inner
        self.tracking = plan.tracking        # as the built-ins have it (jumpcli.control.takeoff.time_ticks reads it)
        self._reset_failure: ControllerError | None = None

    def reset(self) -> None:
        self._reset_failure = None
        try:
            self.inner.reset()
        except Exception as exc:  # noqa: BLE001 - reported by the next command()
            self._reset_failure = _raised(self.name, "reset()", exc)

    def command(self, t_s: float, state: Any) -> Any:
        if self._reset_failure is not None:
            raise self._reset_failure
        try:
            cmd = self.inner.command(t_s, state)
        except Exception as exc:  # noqa: BLE001 - any failure of the plugin is the case's failure
            raise _raised(self.name, f"command() at t = {t_s:.3f} s", exc) from exc
        return check_command(self.name, t_s, cmd)


def plugin_controller(name: str, plan: Any, builtin: Sequence[str] = ()) -> CheckedController:
    """The plugin controller ``name`` for ``plan``, behind :class:`CheckedController`.

    Raises:
        ControllerError: the name names nothing usable (:func:`load_factory`), or its factory raised
            or returned something without ``reset()`` and ``command()``.
    """
    try:
        factory = load_factory(name, builtin)
    except PluginError as exc:
        raise ControllerError(f"controller {exc}" if str(exc).startswith(name) else str(exc)) from None
    try:
        inner = factory(plan)
    except Exception as exc:  # noqa: BLE001 - the factory is the plugin's code
        raise _raised(name, f"its factory {getattr(factory, '__name__', repr(factory))}(plan)", exc) from exc
    return CheckedController(name, inner, plan)
