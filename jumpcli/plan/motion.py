"""The motion file: what the user wants, validated once into a frozen :class:`MotionSpec`.

A motion file is YAML (read by :mod:`jumpcli.yamlio`). Every key, its unit and
its default is listed in the README ("Motion file"). Validation happens here and
only here: each error is one line naming the file, the dotted field and the
problem, and unknown keys get a did-you-mean suggestion. Nothing downstream reads
raw dicts.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from jumpcli.bundled import bundled_motions_dir
from jumpcli.constants import N_FEET, SETTLED_AFTER_S
from jumpcli.errors import InputError
from jumpcli.fields import FieldChecker, kind as _kind
from jumpcli.robots.description import RobotDescription, default_robot, resolve_robot
from jumpcli.plan.terrain import Gap, Terrain, TerrainBox
from jumpcli.yamlio import parse_yaml, read_yaml

GAITS: tuple[str, ...] = ("stand", "pronk", "bound", "trot")
RUNNING_GAITS: tuple[str, ...] = ("pronk", "bound", "trot")
OBSTACLE_KINDS: tuple[str, ...] = ("gap", "hurdle", "platform", "none")
# Per obstacle kind: default x extent (m) and how far past the obstacle the COM lands (m): past the
# far edge of a gap, a hurdle or a mark ("none"), past the near edge of a platform (landing on it).
_OBSTACLE_DEFAULT_WIDTH_M: dict[str, float | None] = {"gap": None, "hurdle": 0.04, "platform": None, "none": 0.0}
# A platform the file leaves without a width holds the landing and the gait after it
# (:func:`platform_default_width_m`): the COM touches down faster than the run-up (a Go1 bound at
# 1.23 m/s covered 1.03 m in the first 0.72 s after touchdown, 1.16x its run speed, and ran off a
# 1.6 m platform's far end); twice the robot's top speed bounds it with margin.
_PLATFORM_SPEED_FACTOR: float = 2.0
_OBSTACLE_DEFAULT_LAND_PAST_M: dict[str, float] = {"gap": 0.30, "hurdle": 0.45, "platform": 0.30, "none": 0.30}
# Lateral half-extent of generated hurdles and platforms, m.
_OBSTACLE_HALF_SPAN_M: float = 1.0
# Limits of the takeoff horizon: every motion they accept plans in a few seconds. A takeoff is one
# push (the paper's: 0.24 s static, 0.4 s running), at most TAKEOFF_MAX_S; the NLP stays small (at
# most TAKEOFF_KNOTS_MAX - 1 intervals); its forward-Euler step lies between a couple of 2 ms control
# ticks and twice the paper's running step. Outside them (60 knots at 0.1 s) planning ran for minutes.
TAKEOFF_KNOTS_MIN: int = 3
TAKEOFF_KNOTS_MAX: int = 51
TAKEOFF_DT_MIN_S: float = 0.005
TAKEOFF_DT_MAX_S: float = 0.05
TAKEOFF_MAX_S: float = 1.0
# A name names the run folder runs/<name>/: it must be a short, plain file name.
NAME_MAX_BYTES: int = 100
AXES: dict[str, tuple[float, float, float]] = {
    "roll": (1.0, 0.0, 0.0),
    "pitch": (0.0, 1.0, 0.0),
    "yaw": (0.0, 0.0, 1.0),
}


@dataclass(frozen=True)
class Takeoff:
    """Takeoff horizon: ``knots`` states, ``knots - 1`` intervals of ``dt_s`` seconds."""

    knots: int = 13
    dt_s: float = 0.02

    @property
    def intervals(self) -> int:
        return self.knots - 1

    @property
    def duration_s(self) -> float:
        return self.intervals * self.dt_s


# The paper's takeoff horizons: 12 intervals of 20 ms from a stand, 16 of 25 ms for a running
# gait (one gait cycle, continued into the jump).
_RUNNING_TAKEOFF = Takeoff(knots=17, dt_s=0.025)
# How far from its start a motion file may put its obstacle or its landing (each coordinate), m: a run-up and a
# jump on the scale of a room or a yard; farther is a typo (a length in mm), refused with its field's name
# before any arithmetic overflows on it.
COURSE_LIMIT_M = 40.0


def default_takeoff(gait: str) -> Takeoff:
    """The takeoff horizon a motion gets when its file leaves ``takeoff`` out: the paper's, by gait."""
    return Takeoff() if gait == "stand" else _RUNNING_TAKEOFF


@dataclass(frozen=True)
class Initial:
    """Initial state. ``com_height_m`` None: the planner's default for the gait (a crouch for stand)."""

    com_height_m: float | None = None
    speed_mps: float = 0.0


@dataclass(frozen=True)
class Landing:
    """Desired COM displacement at touchdown, world frame, metres.

    ``target_m`` (3,): z None means "land at standing height over the terrain there".
    """

    target_xy_m: tuple[float, float] = (0.0, 0.0)
    target_dz_m: float | None = None


@dataclass(frozen=True)
class Rotation:
    """Total rotation over takeoff + flight: ``angle_deg`` about the body-frame unit ``axis_body``.

    ``onset``: fraction of the takeoff that passes before the reference's constant angular
    acceleration starts (0, the default: the paper's eq. 16 over the whole takeoff). A later
    onset asks for the same liftoff spin with less rotation on the ground.
    """

    axis_body: tuple[float, float, float] = (0.0, 0.0, 1.0)
    angle_deg: float = 0.0
    axis_name: str = "yaw"
    onset: float = 0.0


@dataclass(frozen=True)
class Obstacle:
    """The obstacle of a running jump, on the robot's path along world +x.

    World frame: the origin is the robot's standing COM at the start of the run-up.
    ``distance_m`` is from there to the obstacle's near edge; ``width_m`` its extent
    along x (a gap's width, a hurdle's thickness, a platform's length; 0 for "none",
    a mark on flat ground); ``height_m`` a hurdle's or platform's height (0 otherwise).
    The COM lands ``land_past_m`` past the far edge (a platform: past its near edge).
    ``open_ground``: not from the file but placed by :func:`open_ground_mark` for a running
    jump over open ground (a running gait and ``initial.speed``, no ``obstacle`` section): a
    mark at the touchdown, which bounds neither the run-up nor the takeoff's feet.
    """

    kind: str
    distance_m: float
    width_m: float
    height_m: float
    land_past_m: float
    open_ground: bool = False

    @property
    def near_edge_m(self) -> float:
        return self.distance_m

    @property
    def far_edge_m(self) -> float:
        return self.distance_m + self.width_m

    @property
    def landing_x_m(self) -> float:
        """World x of the COM at touchdown."""
        base = self.near_edge_m if self.kind == "platform" else self.far_edge_m
        return base + self.land_past_m

    def terrain_parts(self) -> tuple[tuple[TerrainBox, ...], tuple[Gap, ...]]:
        """The boxes and gaps this obstacle adds to the terrain."""
        lo, hi, h, span = self.near_edge_m, self.far_edge_m, self.height_m, _OBSTACLE_HALF_SPAN_M
        if self.kind == "gap":
            return (), (Gap(name="obstacle", x_min_m=lo, x_max_m=hi),)
        if self.kind == "hurdle":
            return (TerrainBox(name="obstacle", kind="hurdle", min_m=(lo, -span, 0.0), max_m=(hi, span, h)),), ()
        if self.kind == "platform":
            return (TerrainBox(name="obstacle", kind="platform", min_m=(lo, -span, -0.5), max_m=(hi, span, h)),), ()
        return (), ()


@dataclass(frozen=True)
class RunUp:
    """How a running jump's run-up goes (the ``run`` section; see :mod:`jumpcli.run.running`).

    Attributes:
        stand_s: standing before the gait starts, s.
        ramp_s: the speed ramp from 0 to ``initial.speed`` after the gait starts, s.
        steady_cycles: whole gait cycles at full speed before the trigger may fire.
        plan_lead_s: the trigger fires this long before the takeoff cycle starts, s: the
            time the planner has (planning times are charged against it); None: one gait
            cycle.
        plan_latency_s: added to every measured planning time, s (a slower computer, a
            radio link); 0 charges the planning time alone.
        after_landing_s: the gait continues this long after touchdown, s.
    """

    stand_s: float = 0.3
    ramp_s: float = 1.0
    steady_cycles: int = 2
    plan_lead_s: float | None = None
    plan_latency_s: float = 0.0
    after_landing_s: float = 1.0

    def earliest_start_x_m(self, speed_mps: float, period_s: float) -> float:
        """The farthest world x (m) the COM can have reached when the first takeoff cycle this run-up
        allows starts, at ``speed_mps`` with a gait cycle of ``period_s``: the ramp's distance (a
        smoothstep averages half the speed), the steady cycles, then the planning lead and up to a
        cycle until the next takeoff phase."""
        lead_s = period_s if self.plan_lead_s is None else self.plan_lead_s
        return speed_mps * self.ramp_s / 2.0 + speed_mps * (self.steady_cycles * period_s + lead_s + period_s)


@dataclass(frozen=True)
class Physics:
    """Friction coefficient and per-foot normal-force bound (N).

    ``mu`` defaults to the paper's 1.5; ``f_max_n``, left out of the motion file, is the robot's
    (:attr:`jumpcli.robots.params.RobotParams.f_max_default_n`: 0.92 of the vertical force its legs hold in
    the static crouch; 140 N for the Mini Cheetah, 170 N for the Go1).
    """

    mu: float = 1.5
    f_max_n: float = 140.0


@dataclass(frozen=True)
class ReferenceParams:
    """Scalars of the vertical reference acceleration (see :mod:`jumpcli.plan.reference`)."""

    beta: float = -0.1
    gamma: float = 0.45


@dataclass(frozen=True)
class CostWeights:
    """Diagonal weights of the trajectory optimisation cost (docs/method.md eq. 4).

    State weights are per block of x = [p (m), Theta (rad), v (m/s), w (rad/s)];
    ``force`` is per (N)^2, ``foot`` per m^2 of foothold deviation from under the hip;
    ``landing_pos`` per m^2 of ballistic landing miss, ``landing_rot`` per rad^2 of rotation miss.
    The same defaults serve every motion, as in the paper. Along the path a rate error weighs
    against its pose error alike for the turn and for the travel: ``omega / rot = vel / pos``,
    as in :class:`TrackingWeights` (docs/method.md sec. 1 gives what it changed).
    """

    pos: float = 10.0
    rot: float = 10.0
    vel: float = 1.0
    omega: float = 1.0
    terminal_pos: float = 50.0
    terminal_rot: float = 100.0
    terminal_vel: float = 500.0
    terminal_omega: float = 50.0
    force: float = 1e-4
    foot: float = 1e5
    landing_pos: float = 5000.0
    landing_rot: float = 2000.0


@dataclass(frozen=True)
class TrackingWeights:
    """VBOC weights (docs/method.md sec. 4-5) on s = [dp, eta, dv, dw, dp_feet] and du (N).

    The closed loop stays well below 1/ctrl_dt with these. ``omega`` follows the NLP's rule,
    ``omega / rot = vel / pos``. The tracker measures the whole robot's average angular velocity
    (angular momentum over composite inertia), what the flight keeps: at 1e-3 the legs' share
    of the momentum went uncorrected (a lateral jump lifted off rolling at 0.8 rad/s); at 10
    the push was given up for the spin (a bound's hind legs lifted off 0.15 m/s slow to hold
    its pitch rate and landed 0.22 m short of the platform). The default discrete
    Riccati recursion is exact for any of them; the continuous one (``--riccati
    continuous``) goes stiff as ``final_omega`` grows against ``force`` (0.02 needs about 5
    RK4 substeps, 1 about 190). Running jumps scale ``pos`` and ``vel`` by rule (jumpcli.plan.choices);
    ``omega`` keeps the ratio rule, so its static value.
    """

    pos: float = 10.0
    rot: float = 10.0
    vel: float = 1.0
    omega: float = 1.0
    feet: float = 0.01
    force: float = 1e-3
    final_pos: float = 2.0
    final_rot: float = 2.0
    final_vel: float = 2.0
    final_omega: float = 0.02
    landing_pos: float = 200.0
    """Per m^2 of the horizontal touchdown miss a liftoff error causes (ballistic, first order), added to
    ``P_f`` where the takeoff ends on all four feet: the NLP's landing weight against its liftoff
    position weight (``CostWeights.landing_pos / terminal_pos``, 100) times ``final_pos``."""
    landing_rot: float = 80.0
    """Per rad^2 of the turn about the motion's axis missed at touchdown, likewise: ``landing_pos`` times
    the NLP's ``CostWeights.landing_rot / landing_pos`` (0.4)."""


@dataclass(frozen=True)
class MotionSpec:
    """A validated motion file. ``contacts`` (intervals, 4) bool is the resolved schedule, in the legs'
    order of ``robot`` (the robot file's)."""

    name: str
    description: str
    gait: str
    contacts: np.ndarray
    takeoff: Takeoff
    initial: Initial
    landing: Landing
    rotation: Rotation
    terrain: Terrain
    physics: Physics
    reference: ReferenceParams
    weights: CostWeights
    tracking: TrackingWeights
    source: str = "<memory>"
    text: str = ""
    sha256: str = ""
    obstacle: Obstacle | None = None
    run: RunUp = field(default_factory=RunUp)
    given: frozenset[str] = frozenset()
    robot: RobotDescription | None = None
    """The robot it is planned and simulated for (the file's ``robot``, a ``--robot`` override, or the default)."""
    """The keys the motion file set: top-level names and dotted ``section.key`` (explicit keys win over rules)."""

    def __post_init__(self) -> None:
        c = np.array(self.contacts, dtype=bool)
        c.setflags(write=False)
        object.__setattr__(self, "contacts", c)

    @property
    def is_running(self) -> bool:
        """A running jump: a gait run-up in the simulator, the takeoff planned from the measured state."""
        return self.obstacle is not None

    @property
    def landing_xy_world_m(self) -> tuple[float, float] | None:
        """Running jumps: the world xy of the COM at touchdown (fixed by the obstacle); else None."""
        if self.obstacle is None:
            return None
        return (self.obstacle.landing_x_m, self.landing.target_xy_m[1])

    @property
    def nominal_start_xy_m(self) -> tuple[float, float]:
        """Where the takeoff starts when planned without a measured state (``jumpcli plan``), world xy.

        (0, 0) for a static jump; for a running jump, ``landing.target`` short of the touchdown point.
        """
        if self.obstacle is None:
            return (0.0, 0.0)
        return (self.obstacle.landing_x_m - self.landing.target_xy_m[0], 0.0)


# --- validation -------------------------------------------------------------------------------

_Reader = Callable[[Any, str], Any]


_TOP_KEYS = ("name", "description", "robot", "gait", "contacts", "takeoff", "initial", "landing", "rotation",
             "terrain", "obstacle", "run", "physics", "reference", "weights", "tracking")


def check_name(ck: FieldChecker, value: Any, field_name: str) -> str:
    """``value`` as a run name: letters, digits, ``-``, ``_``, ``.``; not starting with ``.`` or ``-``
    (so never ``.`` or ``..``, a hidden folder or an option); at most :data:`NAME_MAX_BYTES` bytes."""
    name = ck.string(value, field_name)
    if not all(ch.isalnum() or ch in "-_." for ch in name):
        raise ck.fail(field_name, f"use letters, digits, '-', '_' or '.', got {name!r}")
    if name[0] in ".-":
        raise ck.fail(field_name, f"must start with a letter, a digit or '_' (it names a folder), got {name!r}")
    size = len(name.encode("utf-8"))
    if size > NAME_MAX_BYTES:
        raise ck.fail(field_name, f"too long: {size} characters, at most {NAME_MAX_BYTES} (it names a folder)")
    return name


def gait_groups(gait: str, front: np.ndarray, left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two groups of feet (4,) bool of a two-beat gait, in the robot's leg order: the group that
    touches down first and the other. trot: front-right with hind-left, then front-left with hind-right;
    bound: the front pair, then the hind pair; pronk (and stand): all four, then none.

    ``front``, ``left``: (4,) bool, each leg's place (from its hip, :attr:`jumpcli.robots.params.RobotParams.leg_front`).
    """
    front, left = np.asarray(front, dtype=bool), np.asarray(left, dtype=bool)
    if gait == "trot":
        first = front != left          # front-right and hind-left
    elif gait == "bound":
        first = front.copy()
    else:
        first = np.ones(N_FEET, dtype=bool)
    return first, ~first if gait in ("trot", "bound") else np.zeros(N_FEET, dtype=bool)


def gait_schedule(gait: str, intervals: int, front: np.ndarray | None = None,
                  left: np.ndarray | None = None) -> np.ndarray:
    """Contact schedule (intervals, 4) bool for one cycle of ``gait`` ending at liftoff.

    stand: all feet down throughout. trot: front-right + hind-left for the first half,
    front-left + hind-right for the second. bound: front pair first half, hind pair second.
    pronk: a short flight (the first quarter) then all four feet down. Which leg is where:
    ``front``, ``left`` (4,) bool (:func:`gait_groups`; needed for trot and bound).
    """
    c = np.zeros((intervals, N_FEET), dtype=bool)
    half = intervals // 2
    if gait == "stand":
        c[:] = True
    elif gait in ("trot", "bound"):
        if front is None or left is None:
            raise ValueError(f"gait_schedule: a {gait} needs the legs' layout")
        first, second = gait_groups(gait, front, left)
        c[:half, first] = True
        c[half:, second] = True
    elif gait == "pronk":
        c[intervals // 4:, :] = True
    else:  # pragma: no cover - validated before
        raise ValueError(gait)
    return c


def _motion_robot(ck: FieldChecker, top: dict[str, Any], robot: RobotDescription | None) -> RobotDescription:
    """The robot of a motion: ``robot`` (an override) if given, else the file's ``robot`` key (a bundled
    name, or a robot file relative to the motion file's folder), else the default robot."""
    if "robot" in top:
        value = top["robot"]
        if not isinstance(value, str):
            raise ck.fail("robot", f"expected a bundled robot's name or a path to a robot file, got {_kind(value)}")
        if robot is None:
            src = Path(ck.source)
            return resolve_robot(value, src.parent if src.suffix in (".yaml", ".yml") else None,
                                 field=f"{ck.source}: robot")
    return robot if robot is not None else default_robot()


def motion_from_dict(data: Any, source: str = "<memory>", text: str = "", robot: RobotDescription | None = None
                     ) -> MotionSpec:
    """Validate a parsed motion file into a :class:`MotionSpec`.

    ``robot``: the robot to plan it for, over the file's own ``robot`` key (``--robot``); None: the
    file's, or the default robot. The robot's leg names key the ``contacts`` table, its layout places
    a gait's feet, its top speed bounds a run-up and its force bound is ``physics.f_max``'s default.

    Raises:
        InputError: one line naming ``source``, the dotted field and the problem (a bad robot file:
            that file and its field).
    """
    from jumpcli.sim.measure import robot_params

    ck = FieldChecker(source)
    top = ck.mapping(data, "", _TOP_KEYS)
    if "name" not in top:
        raise ck.fail("name", "missing (every motion needs a name)")
    name = check_name(ck, top["name"], "name")
    desc = _motion_robot(ck, top, robot)
    params = robot_params(desc)
    description = ck.text(top.get("description"), "description")

    gait = top.get("gait", "stand")
    if gait not in GAITS:
        near = difflib.get_close_matches(str(gait), GAITS, n=1)
        raise ck.fail("gait", f"unknown gait {gait!r}" + (f" (did you mean '{near[0]}'?)" if near else f" (known: {', '.join(GAITS)})"))
    to = ck.mapping(top.get("takeoff"), "takeoff", ("knots", "dt"))
    horizon = default_takeoff(gait)
    takeoff = Takeoff(
        knots=ck.integer(to.get("knots", horizon.knots), "takeoff.knots", lo=TAKEOFF_KNOTS_MIN, hi=TAKEOFF_KNOTS_MAX),
        dt_s=ck.number(to.get("dt", horizon.dt_s), "takeoff.dt", lo=TAKEOFF_DT_MIN_S, hi=TAKEOFF_DT_MAX_S, unit="s"),
    )
    if takeoff.duration_s > TAKEOFF_MAX_S + 1e-9:
        raise ck.fail("takeoff", f"(knots - 1) x dt = {takeoff.intervals} x {takeoff.dt_s:g} s = "
                                 f"{takeoff.duration_s:g} s; a takeoff is one push of at most {TAKEOFF_MAX_S:g} s "
                                 f"(fewer knots or a shorter dt)")
    if "contacts" in top:
        contacts = _contact_table(ck, top["contacts"], takeoff.intervals, params.leg_names)
        gait = "custom" if "gait" not in top else gait
    else:
        contacts = gait_schedule(gait, takeoff.intervals, params.leg_front, params.leg_left)
    if not contacts[-1].any():
        raise ck.fail("contacts", "the last takeoff interval has no foot down: takeoff must end at liftoff")

    ini = ck.mapping(top.get("initial"), "initial", ("height", "speed"))
    initial = Initial(
        com_height_m=None if ini.get("height") is None else ck.number(ini["height"], "initial.height", lo=0.05, hi=0.6, unit="m"),
        speed_mps=ck.number(ini.get("speed", 0.0), "initial.speed", lo=-3.0, hi=3.0, unit="m/s"),
    )

    la = ck.mapping(top.get("landing"), "landing", ("target",))
    tgt = ck.vector(la.get("target", [0.0, 0.0]), "landing.target", (2, 3), "m", limit=COURSE_LIMIT_M)
    landing = Landing(target_xy_m=(tgt[0], tgt[1]), target_dz_m=tgt[2] if len(tgt) == 3 else None)

    ro = ck.mapping(top.get("rotation"), "rotation", ("axis", "angle_deg", "onset"))
    axis_raw = ro.get("axis", "yaw")
    if isinstance(axis_raw, str):
        if axis_raw not in AXES:
            near = difflib.get_close_matches(axis_raw, AXES, n=1)
            raise ck.fail("rotation.axis", f"unknown axis {axis_raw!r}" + (f" (did you mean '{near[0]}'?)" if near else " (roll, pitch, yaw or a body-frame vector [x, y, z])"))
        axis, axis_name = AXES[axis_raw], axis_raw
    else:
        vec = np.array(ck.vector(axis_raw, "rotation.axis", (3,)))
        norm = float(np.linalg.norm(vec))
        if norm < 1e-9:
            raise ck.fail("rotation.axis", "the axis vector must not be zero")
        axis, axis_name = tuple(float(v) for v in vec / norm), "vector"
    rotation = Rotation(axis_body=axis, angle_deg=ck.number(ro.get("angle_deg", 0.0), "rotation.angle_deg", lo=-1080, hi=1080, unit="deg"), axis_name=axis_name,
                        onset=ck.number(ro.get("onset", 0.0), "rotation.onset", lo=0.0, hi=0.8))

    terrain = _terrain(ck, top.get("terrain"))
    run_given = _run_up(ck, top.get("run"))
    obstacle = _obstacle(ck, top.get("obstacle"), platform_default_width_m(params, run_given))
    # A running gait at a speed with no obstacle is a running jump over open ground: the robot
    # cannot start a static jump moving, and the simulator starts a static jump at rest.
    open_ground = (obstacle is None and gait in RUNNING_GAITS and initial.speed_mps != 0.0
                   and "contacts" not in top)
    if open_ground and (terrain.boxes or terrain.gaps):
        raise ck.fail("terrain", f"a {gait} at {initial.speed_mps:g} m/s with no obstacle section is a running "
                                 f"jump over open ground; put what it jumps in an obstacle section (or leave "
                                 f"initial.speed out for a jump from a stand)")
    if obstacle is None and not open_ground:
        if "run" in top:
            raise ck.fail("run", "only a running jump (one with an obstacle section, or a running gait at a "
                                 "speed) has a run-up")
        run = RunUp()
    else:
        if gait not in RUNNING_GAITS:
            raise ck.fail("gait", f"a running jump needs a running gait ({', '.join(RUNNING_GAITS)}), got {gait!r}")
        if "contacts" in top:
            raise ck.fail("contacts", "a running jump continues its gait for the takeoff; leave contacts out")
        speed = initial.speed_mps
        top_speed = params.top_speed_mps
        if not 0.0 < speed <= top_speed:
            raise ck.fail("initial.speed", f"the {gait} of {params.name} runs at more than 0 and at most "
                                           f"{top_speed:g} m/s, got {speed:g} m/s")
        if "target" not in la or landing.target_xy_m[0] <= 0.0:
            what = (f"a {gait} at {speed:g} m/s with no obstacle section is a running jump over open ground; it"
                    if obstacle is None else "a running jump")
            raise ck.fail("landing.target", f"{what} needs its length: the COM's forward displacement "
                                            "[dx, dy] from the start of takeoff to touchdown, dx > 0")
        run = run_given
        if obstacle is None:
            obstacle = open_ground_mark(speed, run, params.gait_period_s, landing.target_xy_m[0])
        boxes, gaps = obstacle.terrain_parts()
        terrain = Terrain(boxes=terrain.boxes + boxes, gaps=terrain.gaps + gaps)

    ph = ck.mapping(top.get("physics"), "physics", ("mu", "f_max"))
    physics = Physics(
        mu=ck.number(ph.get("mu", Physics.mu), "physics.mu", lo=0.0, lo_open=True, hi=5.0),
        f_max_n=ck.number(ph.get("f_max", params.f_max_default_n), "physics.f_max", lo=0.0, lo_open=True, hi=1000.0,
                          unit="N"),
    )

    rp = ck.mapping(top.get("reference"), "reference", ("beta", "gamma"))
    reference = ReferenceParams(
        beta=ck.number(rp.get("beta", ReferenceParams.beta), "reference.beta", lo=-1.0, hi=1.0),
        gamma=ck.number(rp.get("gamma", ReferenceParams.gamma), "reference.gamma", lo=0.0, hi=2.0),
    )

    weights = _weights(ck, top.get("weights"), "weights", CostWeights)
    tracking = _weights(ck, top.get("tracking"), "tracking", TrackingWeights)
    _check_tracking_range(ck, tracking, top.get("tracking") or {})

    given = set(top)
    for section, value in top.items():
        if isinstance(value, dict):
            given.update(f"{section}.{key}" for key in value)
    return MotionSpec(
        name=name, description=description, gait=gait, contacts=contacts, takeoff=takeoff,
        initial=initial, landing=landing, rotation=rotation, terrain=terrain, physics=physics,
        reference=reference, weights=weights, tracking=tracking, source=source, text=text,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest() if text else "", obstacle=obstacle, run=run,
        given=frozenset(given), robot=desc,
    )


def open_ground_mark(speed_mps: float, run: RunUp, period_s: float, jump_dx_m: float) -> Obstacle:
    """The mark of a running jump over open ground (see :class:`Obstacle`), world x, m.

    The nominal takeoff starts where the run-up first allows (:meth:`RunUp.earliest_start_x_m`,
    rounded up to the centimetre) and the mark is at its touchdown, ``jump_dx_m`` further on: the
    jump comes as soon as the run-up is steady, as a running jump marked there would.
    """
    start_x_m = math.ceil(run.earliest_start_x_m(speed_mps, period_s) * 100.0 - 1e-6) / 100.0
    return Obstacle(kind="none", distance_m=round(start_x_m + jump_dx_m, 9), width_m=0.0, height_m=0.0,
                    land_past_m=0.0, open_ground=True)


def platform_default_width_m(robot: Any, run: RunUp) -> float:
    """The length (m, along x, to 0.1 m up) of a platform the motion file gives no width: the landing
    past its near edge (``land_past``'s default), the robot's front ahead of its COM, and the gait's
    travel after touchdown (:func:`jumpcli.run.running._resume_gait`: ``run.after_landing``, at least
    until success is judged) at :data:`_PLATFORM_SPEED_FACTOR` times the robot's top speed."""
    travel_m = _PLATFORM_SPEED_FACTOR * robot.top_speed_mps * max(run.after_landing_s, SETTLED_AFTER_S)
    width_m = _OBSTACLE_DEFAULT_LAND_PAST_M["platform"] + robot.front_extent_m + travel_m
    return math.ceil(width_m * 10.0 - 1e-6) / 10.0


def _obstacle(ck: FieldChecker, value: Any, platform_width_m: float) -> Obstacle | None:
    if value is None:
        return None
    ob = ck.mapping(value, "obstacle", ("kind", "distance", "width", "height", "land_past"))
    if "kind" not in ob:
        raise ck.fail("obstacle.kind", f"missing ({', '.join(OBSTACLE_KINDS)})")
    kind = ob["kind"]
    if kind not in OBSTACLE_KINDS:
        near = difflib.get_close_matches(str(kind), OBSTACLE_KINDS, n=1)
        raise ck.fail("obstacle.kind", f"unknown obstacle {kind!r}" + (f" (did you mean '{near[0]}'?)" if near
                                                                       else f" (known: {', '.join(OBSTACLE_KINDS)})"))
    if "distance" not in ob:
        raise ck.fail("obstacle.distance", "missing: metres from the robot's start to the obstacle's near edge")
    distance = ck.number(ob["distance"], "obstacle.distance", lo=0.0, lo_open=True, hi=COURSE_LIMIT_M, unit="m")
    default_width = platform_width_m if kind == "platform" else _OBSTACLE_DEFAULT_WIDTH_M[kind]
    if kind == "none":
        if ob.get("width", 0.0) != 0.0 or ob.get("height", 0.0) != 0.0:
            raise ck.fail("obstacle", "kind none is a mark on flat ground: it has no width or height")
        width, height = 0.0, 0.0
    else:
        if "width" not in ob and default_width is None:
            raise ck.fail("obstacle.width", f"missing: the {kind}'s extent along the run, m")
        # The 5 m bound is a typo guard on the file's number; a platform's default may be longer.
        width = (ck.number(ob["width"], "obstacle.width", lo=0.0, lo_open=True, hi=5.0, unit="m") if "width" in ob
                 else float(default_width))
        if kind == "gap":
            if "height" in ob:
                raise ck.fail("obstacle.height", "a gap has no height")
            height = 0.0
        else:
            if "height" not in ob:
                raise ck.fail("obstacle.height", f"missing: the {kind}'s height, m")
            height = ck.number(ob["height"], "obstacle.height", lo=0.0, lo_open=True, hi=0.5, unit="m")
    land_past = ck.number(ob.get("land_past", _OBSTACLE_DEFAULT_LAND_PAST_M[kind]), "obstacle.land_past",
                          lo=0.0, hi=5.0, unit="m")
    if kind == "platform" and land_past > width - 0.2:
        raise ck.fail("obstacle.land_past", f"{land_past:g} m lands within 0.2 m of the platform's far end "
                                            f"(width {width:g} m)")
    return Obstacle(kind=kind, distance_m=distance, width_m=width, height_m=height, land_past_m=land_past)


def _run_up(ck: FieldChecker, value: Any) -> RunUp:
    names = tuple(RunUp.__dataclass_fields__)
    keys = {"stand": "stand_s", "ramp": "ramp_s", "steady_cycles": "steady_cycles", "plan_lead": "plan_lead_s",
            "plan_latency": "plan_latency_s", "after_landing": "after_landing_s"}
    assert set(keys.values()) == set(names)
    ru = ck.mapping(value, "run", tuple(keys))
    d = RunUp()
    return RunUp(
        stand_s=ck.number(ru.get("stand", d.stand_s), "run.stand", lo=0.0, hi=10.0, unit="s"),
        ramp_s=ck.number(ru.get("ramp", d.ramp_s), "run.ramp", lo=0.0, hi=10.0, unit="s"),
        steady_cycles=ck.integer(ru.get("steady_cycles", d.steady_cycles), "run.steady_cycles", lo=1, hi=100),
        plan_lead_s=None if ru.get("plan_lead") is None else ck.number(ru["plan_lead"], "run.plan_lead", lo=0.0,
                                                                      lo_open=True, hi=1.0, unit="s"),
        plan_latency_s=ck.number(ru.get("plan_latency", d.plan_latency_s), "run.plan_latency", lo=0.0, hi=5.0,
                                 unit="s"),
        after_landing_s=ck.number(ru.get("after_landing", d.after_landing_s), "run.after_landing", lo=0.0, hi=10.0,
                                  unit="s"),
    )


def _contact_table(ck: FieldChecker, value: Any, intervals: int, legs: tuple[str, ...]) -> np.ndarray:
    table = ck.mapping(value, "contacts", legs)
    missing = [f for f in legs if f not in table]
    if missing:
        raise ck.fail(f"contacts.{missing[0]}", f"missing: the table needs a row for every foot ({', '.join(legs)})")
    c = np.zeros((intervals, N_FEET), dtype=bool)
    for i, foot in enumerate(legs):
        row = table[foot]
        unquoted = isinstance(row, int) and not isinstance(row, bool)
        row = str(row) if isinstance(row, str) or unquoted else row
        if not isinstance(row, str) or set(row) - {"0", "1"}:
            raise ck.fail(f"contacts.{foot}", "expected a string of 0 (swing) and 1 (stance), one per takeoff interval")
        if len(row) != intervals:
            # Unquoted, a row is a number: YAML keeps no leading zeros (0011 reads as 11).
            hint = " (quote the row: unquoted, YAML reads it as a number and drops its leading zeros)" if unquoted else ""
            raise ck.fail(f"contacts.{foot}",
                          f"has {len(row)} entries, takeoff has {intervals} intervals (knots - 1){hint}")
        c[:, i] = [ch == "1" for ch in row]
    return c


def _terrain(ck: FieldChecker, value: Any) -> Terrain:
    te = ck.mapping(value, "terrain", ("platforms", "hurdles", "gaps"))
    boxes: list[TerrainBox] = []
    gaps: list[Gap] = []
    for kind_key, kind in (("platforms", "platform"), ("hurdles", "hurdle")):
        items = te.get(kind_key) or []
        if not isinstance(items, list):
            raise ck.fail(f"terrain.{kind_key}", f"expected a list, got {_kind(items)}")
        for j, item in enumerate(items):
            where = f"terrain.{kind_key}[{j}]"
            it = ck.mapping(item, where, ("name", "x", "y", "height"))
            for req in ("x", "height"):
                if req not in it:
                    raise ck.fail(f"{where}.{req}", "missing")
            x = ck.interval(it["x"], f"{where}.x")
            y = ck.interval(it.get("y", [-2.0, 2.0]), f"{where}.y")
            h = ck.number(it["height"], f"{where}.height", lo=0.0, lo_open=True, hi=2.0, unit="m")
            nm = _terrain_name(ck, it, where, f"{kind}{j}")
            boxes.append(TerrainBox(name=nm, kind=kind, min_m=(x[0], y[0], -0.5 if kind == "platform" else 0.0), max_m=(x[1], y[1], h)))
    items = te.get("gaps") or []
    if not isinstance(items, list):
        raise ck.fail("terrain.gaps", f"expected a list, got {_kind(items)}")
    for j, item in enumerate(items):
        where = f"terrain.gaps[{j}]"
        it = ck.mapping(item, where, ("name", "x"))
        if "x" not in it:
            raise ck.fail(f"{where}.x", "missing")
        x = ck.interval(it["x"], f"{where}.x")
        gaps.append(Gap(name=_terrain_name(ck, it, where, f"gap{j}"), x_min_m=x[0], x_max_m=x[1]))
    return Terrain(boxes=tuple(boxes), gaps=tuple(gaps))


# A terrain item's name is quoted in one-line messages (a failed landing, a refused target): one short line.
TERRAIN_NAME_MAX_CHARS: int = 64


def _terrain_name(ck: FieldChecker, item: dict, where: str, default: str) -> str:
    """``item``'s ``name`` (or ``default``): a non-empty string of at most :data:`TERRAIN_NAME_MAX_CHARS`
    printable characters."""
    if "name" not in item:
        return default
    name = ck.string(item["name"], f"{where}.name")
    if not name.isprintable():
        raise ck.fail(f"{where}.name", f"must be one line of printable characters, got {name!r}")
    if len(name) > TERRAIN_NAME_MAX_CHARS:
        raise ck.fail(f"{where}.name", f"too long: {len(name)} characters, at most {TERRAIN_NAME_MAX_CHARS}")
    return name


# Weights that must be positive, not merely >= 0: tracking.force is VBOC's R, inverted by the
# Riccati equation and the QP (R = 0 is singular).
_POSITIVE_WEIGHTS: dict[str, tuple[str, ...]] = {"tracking": ("force",)}


# The Riccati recursion and VBOC's QP factor R + B'PB in double precision (16 digits): with the largest
# tracking weight more than 1e12 times R (tracking.force) the factor is indefinite to rounding (1e-9 against
# 1e9 failed on forward_jump, 1e-12 against 1 and 1 against 1e12 plan and track). The weights are relative:
# only their ratio is bounded.
TRACKING_WEIGHT_RATIO_MAX: float = 1e12


def _check_tracking_range(ck: FieldChecker, tracking: TrackingWeights, given: dict) -> None:
    """Refuse a ``tracking.force`` below 1/:data:`TRACKING_WEIGHT_RATIO_MAX` of the largest tracking weight,
    naming the largest weight if the file sets it and not ``force``, else ``tracking.force``."""
    name = max(tracking.__dataclass_fields__, key=lambda k: getattr(tracking, k))
    largest = getattr(tracking, name)
    if largest <= TRACKING_WEIGHT_RATIO_MAX * tracking.force:
        return
    decades = f"the Riccati gains hold only within {math.log10(TRACKING_WEIGHT_RATIO_MAX):.0f} decades"
    if name in given and "force" not in given:
        raise ck.fail(f"tracking.{name}", f"must be at most {TRACKING_WEIGHT_RATIO_MAX:g} x tracking.force "
                                          f"({tracking.force:g}), got {largest:g}: {decades}")
    raise ck.fail("tracking.force", f"must be at least {1 / TRACKING_WEIGHT_RATIO_MAX:g} x the largest tracking "
                                    f"weight (tracking.{name} = {largest:g}), got {tracking.force:g}: {decades}")


def _weights(ck: FieldChecker, value: Any, section: str, cls: type) -> Any:
    names = tuple(f for f in cls.__dataclass_fields__)
    w = ck.mapping(value, section, names)
    positive = _POSITIVE_WEIGHTS.get(section, ())
    return cls(**{k: ck.number(v, f"{section}.{k}", lo=0.0, lo_open=k in positive) for k, v in w.items()})


# --- finding and loading ------------------------------------------------------------------------

def bundled_motions() -> dict[str, Path]:
    """Bundled motion files by name (file stem), sorted."""
    return {p.stem: p for p in sorted(bundled_motions_dir().glob("*.yaml"))}


def find_file_or_bundled(arg: str | Path, bundled: dict[str, Path]) -> tuple[Path | None, str]:
    """``arg`` if it is a file, else the bundled file of that bare name (with or without ``.yaml``).

    Returns (path or None, the name looked up), so that the caller can word its own error.
    """
    path = Path(arg)
    stem = path.name[:-5] if path.name.endswith(".yaml") else path.name
    if path.is_file():
        return path, stem
    return (bundled[stem] if stem in bundled and path.parent == Path(".") else None), stem


def resolve_motion_path(arg: str) -> Path:
    """A path as given if it exists; else a bundled motion by name (with or without ``.yaml``)."""
    bundled = bundled_motions()
    found, stem = find_file_or_bundled(arg, bundled)
    if found is not None:
        return found
    near = difflib.get_close_matches(stem, bundled, n=1)
    hint = f" (did you mean the bundled '{near[0]}'?)" if near else " (see `jumpcli motions`)"
    raise InputError(f"{arg}: no such motion file and no bundled motion of that name{hint}")


def load_motion(path: Path, robot: RobotDescription | None = None) -> MotionSpec:
    """Read and validate a motion file (``robot``: see :func:`motion_from_dict`)."""
    data, text = read_yaml(path)
    return motion_from_dict(data, str(path), text, robot)


def motion_from_text(text: str, source: str = "<memory>", robot: RobotDescription | None = None) -> MotionSpec:
    """Validate motion YAML given as text (used by batch sweeps and tests; ``robot``: see :func:`motion_from_dict`)."""
    return motion_from_dict(parse_yaml(text, source), source, text, robot)
