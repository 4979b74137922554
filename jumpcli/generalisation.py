"""The generalisation suite: motions a user would write, drawn with a fixed seed, defaults only.

Each motion carries only the keys that define it (name, description, gait, initial speed,
obstacle, landing target, rotation, terrain): no takeoff, reference, weights or tracking key.
The families and their ranges follow what a user of the tool asks of a Mini Cheetah-sized
robot:

- ``jump``: static jumps to targets up to 0.7 m in any horizontal direction (forward,
  backward, sideways, diagonal), with a yaw turn of -360..360 deg;
- ``flip``: front flips and backflips, in place or travelling up to 0.3 m along the flip;
- ``roll``: barrel rolls both ways, in place or travelling up to 0.3 m sideways or forward;
- ``platform_on`` / ``platform_off``: onto a box 0.1-0.3 m high, or off one onto the ground;
- ``gap``: across a gap 0.2-0.5 m wide;
- ``run_gap``, ``run_hurdle``, ``run_platform``: running jumps out of a pronk, bound or trot at
  0.5-1.3 m/s (up to a slower robot's top speed, when drawn for it) over a gap 0.15-0.5 m, a hurdle
  0.05-0.15 m, or onto a platform up to 0.16 m.

:func:`draw_motions` returns the motion mappings (plain data, as a motion file would hold);
the bundled sweep ``generalisation`` names a seed and a count.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# Per family: how many of each block of ``len(FAMILIES)`` draws it gets (the mix of the suite).
FAMILIES: tuple[tuple[str, int], ...] = (
    ("jump", 5), ("flip", 2), ("roll", 2), ("platform_on", 1), ("platform_off", 1), ("gap", 1),
    ("run_gap", 2), ("run_hurdle", 1), ("run_platform", 1),
)


def _r(x: float, nd: int = 2) -> float:
    return float(round(x, nd))


def _travel(rng: np.random.Generator) -> float:
    """A flip's or roll's travel, m: in place one time in three, else up to 0.3 m."""
    return 0.0 if rng.random() < 1.0 / 3.0 else float(rng.uniform(0.05, 0.3))


def _jump(rng: np.random.Generator, i: int) -> dict[str, Any]:
    d = rng.uniform(0.0, 0.7)
    heading = rng.uniform(-180.0, 180.0)
    yaw = float(rng.uniform(-360.0, 360.0)) if rng.random() < 1.0 / 3.0 else 0.0
    dx, dy = d * math.cos(math.radians(heading)), d * math.sin(math.radians(heading))
    m: dict[str, Any] = {"name": f"g{i:03d}_jump", "description": f"{d:.2f} m at {heading:.0f} deg, yaw {yaw:.0f} deg",
                         "landing": {"target": [_r(dx), _r(dy)]}}
    if abs(yaw) > 1.0:
        m["rotation"] = {"axis": "yaw", "angle_deg": _r(yaw, 0)}
    return m


def _flip(rng: np.random.Generator, i: int) -> dict[str, Any]:
    sign = float(rng.choice([-1.0, 1.0]))   # -360 about pitch: backflip; +360: front flip
    travel = _travel(rng)
    # A backflip travels backwards, a front flip forwards.
    dx = _r(sign * travel)
    kind = "backflip" if sign < 0 else "front flip"
    return {"name": f"g{i:03d}_flip", "description": f"{kind}, {abs(dx):.2f} m of travel",
            "landing": {"target": [dx, 0.0]},
            "rotation": {"axis": "pitch", "angle_deg": _r(360.0 * sign, 0)}}


def _roll(rng: np.random.Generator, i: int) -> dict[str, Any]:
    sign = float(rng.choice([-1.0, 1.0]))
    travel = _travel(rng)
    heading = float(rng.choice([0.0, 90.0 * sign]))
    dx, dy = travel * math.cos(math.radians(heading)), travel * math.sin(math.radians(heading))
    return {"name": f"g{i:03d}_roll", "description": f"barrel roll {360 * sign:+.0f} deg, {travel:.2f} m of travel",
            "landing": {"target": [_r(dx), _r(dy)]},
            "rotation": {"axis": "roll", "angle_deg": _r(360.0 * sign, 0)}}


def _platform_on(rng: np.random.Generator, i: int) -> dict[str, Any]:
    h = rng.uniform(0.1, 0.3)
    edge = rng.uniform(0.25, 0.4)
    past = rng.uniform(0.2, 0.35)
    return {"name": f"g{i:03d}_platform_on", "description": f"onto a {h:.2f} m box {edge:.2f} m ahead",
            "landing": {"target": [_r(edge + past), 0.0]},
            "terrain": {"platforms": [{"name": "box", "x": [_r(edge), _r(edge + 1.0)], "y": [-0.6, 0.6],
                                       "height": _r(h)}]}}


def _platform_off(rng: np.random.Generator, i: int) -> dict[str, Any]:
    h = rng.uniform(0.1, 0.3)
    edge = rng.uniform(0.2, 0.3)
    past = rng.uniform(0.3, 0.45)
    yaw = 180.0 * float(rng.choice([-1.0, 1.0])) if rng.random() < 1.0 / 3.0 else 0.0
    m: dict[str, Any] = {"name": f"g{i:03d}_platform_off", "description": f"off a {h:.2f} m box, {past:.2f} m beyond",
                         "landing": {"target": [_r(edge + past), 0.0]},
                         "terrain": {"platforms": [{"name": "box", "x": [-0.6, _r(edge)], "y": [-0.6, 0.6],
                                                    "height": _r(h)}]}}
    if yaw:
        m["rotation"] = {"axis": "yaw", "angle_deg": _r(yaw, 0)}
    return m


def _gap(rng: np.random.Generator, i: int) -> dict[str, Any]:
    w = rng.uniform(0.2, 0.5)
    near = rng.uniform(0.25, 0.3)
    past = rng.uniform(0.25, 0.35)
    return {"name": f"g{i:03d}_gap", "description": f"across a {w:.2f} m gap",
            "landing": {"target": [_r(near + w + past), 0.0]},
            "terrain": {"gaps": [{"name": "gap", "x": [_r(near), _r(near + w)]}]}}


# The run-up speeds drawn, m/s: up to what a Mini Cheetah user asks, or a slower robot's top speed.
RUN_SPEED_MPS: tuple[float, float] = (0.5, 1.3)


def _running(rng: np.random.Generator, i: int, kind: str, top_speed_mps: float = RUN_SPEED_MPS[1]) -> dict[str, Any]:
    gait = str(rng.choice(["pronk", "bound", "trot"]))
    speed = _r(rng.uniform(RUN_SPEED_MPS[0], min(RUN_SPEED_MPS[1], top_speed_mps)))
    obstacle: dict[str, Any] = {"kind": kind, "distance": 3.2}
    if kind == "gap":
        obstacle["width"] = _r(rng.uniform(0.15, 0.5))
        what = f"a {obstacle['width']:.2f} m gap"
    elif kind == "hurdle":
        obstacle["height"] = _r(rng.uniform(0.05, 0.15))
        what = f"a {obstacle['height']:.2f} m hurdle"
    else:
        obstacle["height"] = _r(rng.uniform(0.05, 0.16))
        what = f"onto a {obstacle['height']:.2f} m platform"
    # The jump's length, as a user would choose it: from a takeoff cycle that ends with the front
    # feet short of the obstacle (a cycle's travel, a body's half length) to the landing past it.
    past = {"gap": 0.30, "hurdle": 0.45, "platform": 0.30}[kind]
    beyond = past + (obstacle.get("width", 0.04) if kind != "platform" else 0.0)
    # Feet short of a gap; the trunk's front (a quarter metre ahead of the COM) short of a box.
    body = 0.23 if kind == "gap" else 0.30
    dx = beyond + body + speed * 0.4 + rng.uniform(0.1, 0.35)
    return {"name": f"g{i:03d}_run_{kind}", "description": f"{gait} at {speed:.2f} m/s over {what}",
            "gait": gait, "initial": {"speed": speed}, "obstacle": obstacle, "landing": {"target": [_r(dx), 0.0]}}


_DRAW = {
    "jump": _jump, "flip": _flip, "roll": _roll, "platform_on": _platform_on, "platform_off": _platform_off,
    "gap": _gap,
}
_RUNNING = {"run_gap": "gap", "run_hurdle": "hurdle", "run_platform": "platform"}


SEED: int = 2026
COUNT: int = 64


def sweep_text(seed: int = SEED, count: int = COUNT, robot: str | None = None) -> str:
    """The bundled sweep ``generalisation`` (motions/sweeps/generalisation.yaml): the drawn motions written in
    place, both controllers. ``python -m jumpcli.generalisation`` writes it. ``robot`` (a bundled robot's name or
    a robot file): every motion names it, its running jumps drawn within its top speed (:func:`draw_motions`)."""
    from jumpcli.yamlio import dump_yaml

    motions = draw_motions(seed, count, _top_speed_mps(robot))
    if robot is not None:
        motions = [{**m, "robot": robot} for m in motions]
    head = (f"# Written by `python -m jumpcli.generalisation` (seed {seed}, {count} motions): do not edit by hand.\n")
    body = {"name": "generalisation",
            "description": (f"{count} motions drawn with seed {seed} over what a user would write, each with only "
                            "the keys that define it (the defaults choose the rest): static jumps in every "
                            "direction with yaw, flips, barrel rolls, onto and off platforms, across gaps, and "
                            "running jumps from a pronk, bound or trot over gaps, hurdles and onto platforms."),
            "controllers": ["vboc", "open-loop"], "motions": motions}
    return head + dump_yaml(body)


def _top_speed_mps(robot: str | None) -> float:
    """The run-up's top speed of ``robot`` (a bundled robot's name or a robot file; None: no bound), m/s."""
    if robot is None:
        return math.inf
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params

    return robot_params(resolve_robot(robot)).top_speed_mps


def draw_motions(seed: int, count: int, top_speed_mps: float = math.inf) -> list[dict[str, Any]]:
    """``count`` motion mappings drawn with ``seed``: the families in :data:`FAMILIES`' proportions, in turn. The
    running jumps' speeds are drawn over :data:`RUN_SPEED_MPS`, up to ``top_speed_mps`` (a robot's top speed: the
    Go1's 1.25 m/s, where faster draws were refused); the same draws of the generator either way."""
    rng = np.random.default_rng(seed)
    order = [name for name, n in FAMILIES for _ in range(n)]
    families = [order[i % len(order)] for i in range(count)]
    return [_running(rng, i, _RUNNING[fam], top_speed_mps) if fam in _RUNNING else _DRAW[fam](rng, i)
            for i, fam in enumerate(families)]


def generalisation_family(label: str) -> str:
    """The family of a generalisation case from its name (``g012_run_gap`` -> ``run_gap``)."""
    return label.split("_", 1)[1] if label.startswith("g") and "_" in label else label


if __name__ == "__main__":  # pragma: no cover - writes the bundled sweep
    from pathlib import Path

    out = Path(__file__).resolve().parent.parent / "motions" / "sweeps" / "generalisation.yaml"
    out.write_text(sweep_text())
    print(f"wrote {out}")
