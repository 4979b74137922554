"""The robot as the planner and controllers see it: what is measured from its MJCF, and the rules on top.

:class:`RobotParams` holds what MuJoCo measures on the compiled model at the robot file's standing
keyframe (:func:`jumpcli.sim.measure.measure_robot`): masses and inertias, hip and foot positions,
link lengths, joint and torque limits, the legs' reflected inertia, the vertical force each leg
holds within its torque limits. Every other number a stage needs of the robot is a rule stated
here, a property of :class:`RobotParams`, the same for every robot; each rule's constant is the one
that reproduces the value the Mini Cheetah was tuned with (named in the comment). Three scales
carry them from one robot to another:

- **lengths** scale with the leg: ``leg_length_m``, thigh plus shank (hip axis to foot centre,
  straight), or the hip height at the stand pose; or they are a leg posture (a knee flexion);
- **times and speeds** by dynamic similarity: a gait period ``~ sqrt(h / g)``, a top speed at a
  fixed Froude number ``v^2 / (g h)``;
- **forces** by the torque limits: the vertical force each leg holds at the stand pose
  (``force_bound_n``); **joint gains** by the legs' reflected inertia at a fixed bandwidth and
  damping ratio.

Body frame: x forward, y left, z up, origin at the whole robot's COM at the stand pose. Per-leg
arrays follow the robot file's leg order (``leg_names``), joint arrays its joints leg-major
(abduction, hip, knee per leg; ``joint_names``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np


from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.robots.kinematics import LegGeometry

# --- rules: the constants, each with the Mini Cheetah value it reproduces ------------------------------

# Planner reach: the hip-to-foot distance at this knee flexion (83 deg). A nearly straight leg cannot
# deliver force: as it extends the knee's lever arm vanishes and the joint runs into its stop
# (docs/model.md: a reach of 0.36 m leaned on a straight leg; 0.30 m halved the landing error).
# Mini Cheetah: 0.322 m.
PLANNER_KNEE_FLEXION_RAD: float = 1.45
# At touchdown no leg reaches further than at this knee flexion (80 deg): a straight leg meets the
# ground stiffly. Mini Cheetah: 0.328 m (was 0.33 m).
LANDING_KNEE_FLEXION_RAD: float = 1.40
# Force bounds, rounded to FORCE_ROUND_N. The planner's per-foot f_max: this fraction of
# ``force_bound_crouch_n``, the least vertical force a leg holds in the static jump's crouch, where the
# push starts with the knees most flexed (their lever longest): a push within it is within the
# torque limits over the whole stroke, 8 % kept for the legs' own dynamics (Mini Cheetah: 153 N ->
# 140 N). The run-up gait's bound and the landing's cap act about the stand pose: fractions of
# ``force_bound_n``, the same at the stand pose (Mini Cheetah 186 N -> 150 N, 160 N).
F_MAX_FRACTION: float = 0.92
GAIT_F_MAX_FRACTION: float = 0.8
LANDING_FORCE_FRACTION: float = 0.85
FORCE_ROUND_N: float = 5.0
# Lengths as fractions of ``leg_length_m`` (thigh + shank; Mini Cheetah 0.404 m): the static crouch
# (0.08 m), the gait's swing apex (0.08 m), the takeoff swing's bump (0.06 m), the legs pulled in after
# liftoff (0.20 m) and tucked over higher ground (0.12 m), the Raibert step's bound (0.15 m), the lowest
# hip height the planner's SRB may take (0.15 m) and a crouch may start from (0.10 m), the gait's
# body-height range (0.18-0.34 m).
CROUCH_FRACTION: float = 0.2
GAIT_SWING_FRACTION: float = 0.2
TAKEOFF_SWING_FRACTION: float = 0.15
RETRACT_FRACTION: float = 0.5
TUCK_FRACTION: float = 0.3
RAIBERT_MAX_FRACTION: float = 0.37
MIN_HIP_HEIGHT_FRACTION: float = 0.37
MIN_START_HIP_FRACTION: float = 0.25
GAIT_BODY_HEIGHT_RANGE_FRACTION: tuple[float, float] = (0.45, 0.84)
# Dynamic similarity on the stand hip height h (Mini Cheetah 0.300 m, Go1 0.288 m): the run-up's top
# speed at Froude number v^2 / (g h) = 0.58, rounded down to SPEED_ROUND_MPS (Mini Cheetah 1.3 m/s,
# Go1 1.25); the gait period 1.43 sqrt(h / g) (0.25 s), rounded to PERIOD_ROUND_S. The top speed is
# where our run-up gait and running takeoff are verified, not the robots' (the real ones run near
# 3.5 m/s): over gaps, hurdles and onto platforms from each gait at the generaliser's distance and
# jump length, the first failure the speed causes is the Go1's pronk over a 0.3 m gap at 1.3 m/s
# (Froude 0.599; it lands at 1.0-1.25); the rule sits 3 % below it (README, Robots).
TOP_SPEED_FROUDE: float = 0.58
SPEED_ROUND_MPS: float = 0.05
GAIT_PERIOD_SQRT_H_G: float = 1.43
PERIOD_ROUND_S: float = 0.01
# Joint PD gains: kp = I w^2, kd = 2 zeta I w on every joint of a leg, I the leg's reflected inertia
# about its hip axis at the stand pose (links and rotor armature; Mini Cheetah 0.00786 kg m^2). The
# flight and swing PD: w = 71.3 rad/s, zeta = 0.89 (the Mini Cheetah's tuned 40 N m/rad, 1 N m s/rad);
# settling holds the weight-carrying pose twice as stiff and damped (80, 2).
FLIGHT_BANDWIDTH_RADPS: float = 71.3
FLIGHT_DAMPING_RATIO: float = 0.892
SETTLE_GAIN_FACTOR: float = 2.0
# A Cartesian spring-damper on a swinging foot (the run-up's swing, a running takeoff's swing):
# k = m w^2, d = 2 zeta m w on the foot's effective mass m = I / L^2 (L the stand hip-to-foot length;
# Mini Cheetah 0.087 kg): w = 152 rad/s, zeta = 1.52 (the Mini Cheetah's tuned 2000 N/m, 40 N s/m).
SWING_BANDWIDTH_RADPS: float = 151.7
SWING_DAMPING_RATIO: float = 1.516
# The landing's stance legs get this fraction of the flight kd as extra joint damping (0.3 N m s/rad).
LANDING_STANCE_KD_FRACTION: float = 0.3
# The payload's inertia box: these fractions of the trunk's collision geoms' bounding box
# (Mini Cheetah: 0.38 x 0.098 x 0.10 m -> 0.30 x 0.09 x 0.05 m).
PAYLOAD_BOX_FRACTION: tuple[float, float, float] = (0.8, 0.9, 0.5)


def payload_box_from_trunk_m(trunk_box_m: tuple[float, float, float]) -> tuple[float, float, float]:
    """Full sides (x, y, z) of a payload's inertia box, m: :data:`PAYLOAD_BOX_FRACTION` of the trunk's
    collision box ``trunk_box_m`` (m)."""
    return tuple(float(f * s) for f, s in zip(PAYLOAD_BOX_FRACTION, trunk_box_m))  # type: ignore[return-value]


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """``arrays`` as a tuple, each made read-only: a derived property computed once per parameter set
    (:func:`functools.cached_property`) and handed to every caller must not be changed by one of them."""
    for a in arrays:
        a.flags.writeable = False
    return arrays


def _round_to(x: float, step: float) -> float:
    return round(round(x / step) * step, 9)


@dataclass(frozen=True, eq=False)
class RobotParams:
    """What MuJoCo measures on the robot at its stand keyframe (see :func:`jumpcli.sim.measure.measure_robot`).

    Attributes:
        name: the robot's name (its robot file's); mjcf_sha256: its MJCF's SHA-256.
        leg_names: (4,) the legs, robot-file order; joint_names: (12,) the MJCF joints, leg-major.
        mass_kg: total mass, trunk + legs (+ rotors).
        inertia_body_kgm2: (3, 3) whole-robot inertia about its COM at the stand pose, body frame.
        com_in_trunk_m: (3,) whole-robot COM at stand, in the trunk body's frame (trunk origin).
        hip_pos_body_m: (4, 3) hip-joint anchors at the stand pose, relative to the COM, body frame.
        foot_pos_stand_body_m: (4, 3) foot-contact points at stand, relative to the COM, body frame.
        com_height_stand_m: COM height above flat ground at the stand keyframe, feet touching.
        hip_height_stand_m: the hips' mean height above the ground at stand.
        thigh_length_m, shank_length_m: (4,) hip axis to knee axis, knee axis to foot centre.
        knee_lateral_m: (4,) the knee's lateral offset from the hip joint (along the hip axis).
        foot_radius_m: radius of the sphere feet.
        torque_limit_nm: (12,) motor limits (symmetric), N m.
        joint_range_rad: (12, 2) joint limits, rad.
        stand_joint_pos_rad: (12,) stand keyframe joint angles.
        leg_inertia_kgm2: (4,) each leg's reflected inertia about its hip axis at stand, trunk held (the
            joint-space mass matrix's hip entry: links and rotor armature).
        stand_leg_length_m: (4,) hip-to-contact distance at stand.
        force_bound_n: (4,) the largest vertical ground force each leg holds at the stand pose with no
            joint beyond its torque limit (trunk held, ``|J^T f| <= tau_max`` per joint).
        force_bound_crouch_n: (4,) the same in the static jump's crouch (the trunk :attr:`crouch_depth_m`
            lower, the feet where they stand).
        trunk_box_m: (3,) full sides of the trunk's collision geoms' bounding box, trunk frame, m.
        front_extent_m: how far the robot's collision geoms, the feet aside, reach ahead of its COM at the stand pose,
            m (the front of its trunk and legs: the feet stand ahead of the hips).
        legs: the legs' closed-form kinematics (:class:`jumpcli.robots.kinematics.LegGeometry`; None for
            a hand-made parameter set, which then has no joint-torque statics).
        abduction_per_lean: (4,) per leg, its abduction joint's turn per radian of sideways lean of its
            hip-to-foot line in the single rigid body's frame, feet planted and the whole robot not turning,
            at the stand pose (:func:`jumpcli.sim.measure.abduction_per_lean`; rad/rad, the joint's sense).
            None for a hand-made parameter set: then no lean bound (:attr:`stance_abduction_model`).
        abduction_per_roll: (4,) per leg, its abduction joint's turn per radian the whole robot rolls about the
            body's x over its planted feet, the COM still, at the stand pose
            (:func:`jumpcli.sim.measure.abduction_per_roll`; rad/rad, the joint's sense). None: the lean bound
            alone (:attr:`stance_roll_abduction`).
        flight_roll_per_abduction: how far the trunk rolls per radian the abduction joints turn together in flight,
            the robot's angular momentum held at zero, at the stand pose
            (:func:`jumpcli.sim.measure.flight_roll_per_abduction`; rad/rad, negative). None: no landing roll
            (:meth:`capture_roll_rad`).
        joint_inertia_kgm2: (12,) each leg joint's reflected inertia at the stand pose, trunk held: the
            joint-space mass matrix's diagonal (the links beyond the joint about its axis and the rotor's armature;
            kg m^2). A static takeoff's torque rows keep each joint's inertial torque at the posed motion in
            reserve (:meth:`jumpcli.plan.trajopt._Problem._torque_maps`). None for a hand-made parameter set: no
            reserve.
    """

    name: str
    mjcf_sha256: str
    leg_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    mass_kg: float
    inertia_body_kgm2: np.ndarray
    com_in_trunk_m: np.ndarray
    hip_pos_body_m: np.ndarray
    foot_pos_stand_body_m: np.ndarray
    com_height_stand_m: float
    hip_height_stand_m: float
    thigh_length_m: np.ndarray
    shank_length_m: np.ndarray
    knee_lateral_m: np.ndarray
    foot_radius_m: float
    torque_limit_nm: np.ndarray
    joint_range_rad: np.ndarray
    stand_joint_pos_rad: np.ndarray
    leg_inertia_kgm2: np.ndarray
    stand_leg_length_m: np.ndarray
    force_bound_n: np.ndarray
    force_bound_crouch_n: np.ndarray
    trunk_box_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    front_extent_m: float = 0.0
    legs: LegGeometry | None = None
    abduction_per_lean: np.ndarray | None = None
    abduction_per_roll: np.ndarray | None = None
    flight_roll_per_abduction: float | None = None
    joint_inertia_kgm2: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("abduction_per_lean", "abduction_per_roll", "joint_inertia_kgm2"):
            if getattr(self, name) is not None:
                arr = np.array(getattr(self, name), dtype=float)
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)
        for name in ("inertia_body_kgm2", "com_in_trunk_m", "hip_pos_body_m", "foot_pos_stand_body_m",
                     "thigh_length_m", "shank_length_m", "knee_lateral_m", "torque_limit_nm", "joint_range_rad",
                     "stand_joint_pos_rad", "leg_inertia_kgm2", "stand_leg_length_m", "force_bound_n",
                     "force_bound_crouch_n"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.inertia_body_kgm2.shape != (3, 3) or self.hip_pos_body_m.shape != (N_FEET, 3):
            raise ValueError("RobotParams: inertia must be (3, 3) and hip positions (4, 3)")
        if len(self.leg_names) != N_FEET or len(self.joint_names) != 3 * N_FEET:
            raise ValueError("RobotParams: four legs of three joints")
        if not self.mass_kg > 0:
            raise ValueError("RobotParams: mass must be positive")

    # --- layout -----------------------------------------------------------------------------------

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2

    @property
    def leg_front(self) -> np.ndarray:
        """(4,) bool: the leg's hip is ahead of the COM (a front leg)."""
        return self.hip_pos_body_m[:, 0] > 0.0

    @property
    def leg_left(self) -> np.ndarray:
        """(4,) bool: the leg's hip is left of the COM (y > 0)."""
        return self.hip_pos_body_m[:, 1] > 0.0

    def leg_index(self, front: bool, left: bool) -> int:
        """The index of the front-left, front-right, hind-left or hind-right leg."""
        hits = np.flatnonzero((self.leg_front == front) & (self.leg_left == left))
        if hits.size != 1:     # pragma: no cover - measure_robot checks the layout
            raise ValueError(f"{self.name}: no single {'front' if front else 'hind'}-{'left' if left else 'right'} leg")
        return int(hits[0])

    # --- lengths ------------------------------------------------------------------------------------

    @property
    def leg_length_m(self) -> float:
        """Thigh plus shank, mean over the legs, m: the length the length rules scale with."""
        return float(np.mean(self.thigh_length_m + self.shank_length_m))

    def leg_length_at_flexion_m(self, knee_flexion_rad: float) -> np.ndarray:
        """(4,) hip-to-contact distance of a leg pointing straight down with the knee flexed by this much, m:
        ``sqrt(dy^2 + l1^2 + l2^2 + 2 l1 l2 cos(knee)) + r``."""
        l1, l2, dy = self.thigh_length_m, self.shank_length_m, self.knee_lateral_m
        return np.sqrt(dy * dy + l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * math.cos(knee_flexion_rad)) + self.foot_radius_m

    @functools.cached_property
    def stance_abduction_model(self) -> tuple[np.ndarray, np.ndarray] | None:
        """How far a planted leg's abduction joint turns as the planner's single rigid body leans its legs sideways:
        ``(gain, range)``, each (4,) and (4, 2), with which the joint turns, from its stand angle and in the sense
        of its leg's lean ``lean_i`` (rad, about the body's x, of its hip-to-foot line), by about
        ``lean_i + gain_i * mean(lean)`` over the legs down, within ``range`` (its joint range from the stand
        angle, in that sense). A lean the legs share (a push sideways, the body rolling over its feet) turns the
        trunk the other way as well (:attr:`abduction_per_lean` = 1 + gain: a Go1's abduction joints turn 2.9
        times as far as its legs lean at the stand pose, 2.3 times in the static crouch; measured at the stand
        pose, where the legs are longest and the ratio largest: a push leans its legs furthest at liftoff,
        near the stand height); leans that cancel (the body turning about its vertical over the feet, front and
        hind legs leaning opposite ways) do not. None without :attr:`abduction_per_lean`. Formed once per parameter
        set (read-only arrays): the planner reads it at every knot of each plan's lean check."""
        ratio = self.abduction_per_lean
        if ratio is None:
            return None
        sense = np.where(ratio < 0.0, -1.0, 1.0)
        travel = (self.joint_range_rad[0::3] - self.stand_joint_pos_rad[0::3, None]) * sense[:, None]
        return _read_only(np.abs(ratio) - 1.0, np.sort(travel, axis=1))

    @functools.cached_property
    def stance_roll_abduction(self) -> tuple[np.ndarray, np.ndarray] | None:
        """How far a planted leg's abduction joint turns as the planner's single rigid body rolls over its feet
        (about the body's x, by ``roll`` rad from level), beyond what :attr:`stance_abduction_model` makes of the
        legs' lean: ``(extra, full)``, each (4,), in the sense of that model's leans, with which the joint turns by
        ``lean_i + gain_i * mean(lean) + extra_i * roll``; ``full_i`` is the whole turn per radian of roll
        (:attr:`abduction_per_roll`), what a roll the single rigid body does not see (its attitude's lag behind
        its angular velocity, :func:`jumpcli.plan.trajopt.attitude_lag_rad`) turns the joint by.

        The lean model is measured with the robot not turning; rolled over its feet, the SRB leans each leg by
        ``d lean_i / d roll`` (its hip-to-foot line turning about the COM: ``-(e_z c_z + e_y c_y) / (e_y^2 + e_z^2)``
        with ``e`` hip to foot and ``c`` COM to foot at the stand pose, body frame), which that model turns into
        ``(1 + gain_i)`` times as much, while the trunk carries the robot's angular momentum nearly alone and the
        joint turns by ``full_i`` (a Go1 3.1 rad per rad of roll, the lean model 2.7: a barrel roll's liftoff at
        21 deg of roll drove the joints into their 49 deg stops before the feet left). None without both
        :attr:`abduction_per_lean` and :attr:`abduction_per_roll`. Formed once per parameter set, as that model."""
        model = self.stance_abduction_model
        if model is None or self.abduction_per_roll is None:
            return None
        gain, _ = model
        full = self.abduction_per_roll * np.where(self.abduction_per_lean < 0.0, -1.0, 1.0)
        e = self.foot_pos_stand_body_m - self.hip_pos_body_m
        c = self.foot_pos_stand_body_m
        lean_per_roll = -(e[:, 2] * c[:, 2] + e[:, 1] * c[:, 1]) / (e[:, 1] ** 2 + e[:, 2] ** 2)
        return _read_only(full - (1.0 + gain) * lean_per_roll, full)

    def capture_roll_rad(self, lateral_speed_mps: float) -> float:
        """The roll (rad, about the landing heading's x, toward the side it moves to) a landing at
        ``lateral_speed_mps`` sideways (m/s, along the heading's y) asks of the whole robot at touchdown: 0, or,
        when the landing's capture step is beyond what its abduction joints reach in flight, the roll its trunk
        takes back as they swing to their stops (``-flight_roll_per_abduction`` times their travel), so that the
        trunk, turned back by the swing, arrives level with the legs out.

        The capture step: the legs out to where the linear inverted pendulum's capture point
        ``|v| sqrt(h / g)`` (``h`` the standing COM height) lies past the stance's footprint (the feet's
        farthest sideways, at the stand pose), at the angle ``atan(step / h)`` in the world. In the air the legs
        turn in the world by ``1 + flight_roll_per_abduction`` of their joints' turn (a Go1 0.37: its trunk rolls
        back the rest), so the step needs its joints turned by that angle over ``1 + flight_roll_per_abduction``;
        beyond their travel (:attr:`stance_abduction_model`'s, the least of the legs') the joints reach their stops
        with the trunk rolled back by the whole swing and the legs short of the step. Go1 jumps of 0.58-0.67 m
        sideways (1.4-1.6 m/s: steps of 22-26 deg, 59-71 deg of abduction for its 49) touched down with their
        trunks rolled 28-37 deg away from the step and their legs at the stops: of three such jumps in a fresh
        draw of the generalisation families one rolled over and two landed 15-19 % off; landed rolled 31 deg into
        the step, the three land 6-13 % off (the 40-jump study's 0.5 m ones 6 % instead of 16 %). None of the
        Mini Cheetah's landings need it (its joints reach 42 deg of step in flight). Without
        :attr:`flight_roll_per_abduction`: 0.
        """
        model = self.stance_abduction_model
        k = self.flight_roll_per_abduction
        if model is None or k is None:
            return 0.0
        h = self.com_height_stand_m
        footprint = float(np.max(np.abs(self.foot_pos_stand_body_m[:, 1])))
        step = abs(lateral_speed_mps) * math.sqrt(h / GRAVITY_MPS2) - footprint
        travel = float(np.min(np.abs(model[1])))
        if step <= 0.0 or math.atan2(step, h) <= travel * (1.0 + k):
            return 0.0
        return math.copysign(-k * travel, lateral_speed_mps)

    @property
    def leg_reach_max_m(self) -> np.ndarray:
        """(4,) the planner's bound on |foot - hip|: the leg at :data:`PLANNER_KNEE_FLEXION_RAD`."""
        return self.leg_length_at_flexion_m(PLANNER_KNEE_FLEXION_RAD)

    @property
    def landing_leg_length_m(self) -> float:
        """The longest leg (hip to contact) at touchdown: :data:`LANDING_KNEE_FLEXION_RAD`, m."""
        return float(np.min(self.leg_length_at_flexion_m(LANDING_KNEE_FLEXION_RAD)))

    @property
    def crouch_depth_m(self) -> float:
        """How far below the stand height a static jump starts, m (:data:`CROUCH_FRACTION` of the leg)."""
        return CROUCH_FRACTION * self.leg_length_m

    @property
    def min_hip_height_m(self) -> float:
        """The planner's floor on the hips' height above the stance feet, m."""
        return MIN_HIP_HEIGHT_FRACTION * self.leg_length_m

    @property
    def min_start_hip_height_m(self) -> float:
        """The lowest hip height a takeoff may start from, m."""
        return MIN_START_HIP_FRACTION * self.leg_length_m

    @property
    def retract_length_m(self) -> float:
        """Hip-to-foot-centre length the legs pull in to after liftoff, m."""
        return RETRACT_FRACTION * self.leg_length_m

    @property
    def tuck_length_m(self) -> float:
        """Hip-to-foot-centre length of a leg tucked over higher ground, m."""
        return TUCK_FRACTION * self.leg_length_m

    @property
    def takeoff_swing_height_m(self) -> float:
        """The bump of a foot swinging during a running takeoff, m."""
        return TAKEOFF_SWING_FRACTION * self.leg_length_m

    @property
    def gait_swing_height_m(self) -> float:
        """The run-up gait's swing apex, m."""
        return GAIT_SWING_FRACTION * self.leg_length_m

    @property
    def raibert_max_m(self) -> float:
        """Bound on the run-up's foothold offset from the neutral point, per axis, m."""
        return RAIBERT_MAX_FRACTION * self.leg_length_m

    @property
    def gait_body_height_range_m(self) -> tuple[float, float]:
        lo, hi = GAIT_BODY_HEIGHT_RANGE_FRACTION
        return (lo * self.leg_length_m, hi * self.leg_length_m)

    @property
    def payload_box_m(self) -> tuple[float, float, float]:
        """Full side lengths (x, y, z) of a payload's inertia box, m: :data:`PAYLOAD_BOX_FRACTION` of the trunk's box."""
        return payload_box_from_trunk_m(self.trunk_box_m)

    # --- times and speeds --------------------------------------------------------------------------

    @property
    def top_speed_mps(self) -> float:
        """The run-up's top speed, m/s: Froude number :data:`TOP_SPEED_FROUDE` on the stand hip height,
        rounded down to :data:`SPEED_ROUND_MPS`."""
        v = math.sqrt(TOP_SPEED_FROUDE * GRAVITY_MPS2 * self.hip_height_stand_m)
        return round(math.floor(v / SPEED_ROUND_MPS + 1e-9) * SPEED_ROUND_MPS, 9)

    @property
    def gait_period_s(self) -> float:
        """The run-up gait's cycle, s: :data:`GAIT_PERIOD_SQRT_H_G` ``sqrt(h / g)``, rounded to :data:`PERIOD_ROUND_S`."""
        return _round_to(GAIT_PERIOD_SQRT_H_G * math.sqrt(self.hip_height_stand_m / GRAVITY_MPS2), PERIOD_ROUND_S)

    # --- forces -------------------------------------------------------------------------------------

    def _force_rule(self, fraction: float, bound: np.ndarray | None = None) -> float:
        b = self.force_bound_n if bound is None else bound
        return _round_to(fraction * float(np.min(b)), FORCE_ROUND_N)

    @property
    def f_max_default_n(self) -> float:
        """The planner's per-foot normal-force bound when the motion sets none (``physics.f_max``), N: from the
        force bound in the crouch."""
        return self._force_rule(F_MAX_FRACTION, self.force_bound_crouch_n)

    @property
    def gait_f_max_n(self) -> float:
        """The run-up gait's per-foot normal-force bound, N."""
        return self._force_rule(GAIT_F_MAX_FRACTION)

    @property
    def landing_force_max_n(self) -> float:
        """The landing's cap on each foot's normal force, N."""
        return self._force_rule(LANDING_FORCE_FRACTION)

    # --- gains --------------------------------------------------------------------------------------

    def _joint_gains(self, omega: float, zeta: float, factor: float = 1.0) -> tuple[tuple[float, ...], tuple[float, ...]]:
        inertia = np.repeat(self.leg_inertia_kgm2, 3)
        kp = factor * inertia * omega * omega
        kd = factor * 2.0 * zeta * inertia * omega
        return tuple(float(v) for v in kp), tuple(float(v) for v in kd)

    @property
    def flight_gains(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(12,) kp, N m/rad, and (12,) kd, N m s/rad, of the legs in the air and of a swing leg's joint PD."""
        return self._joint_gains(FLIGHT_BANDWIDTH_RADPS, FLIGHT_DAMPING_RATIO)

    @property
    def settle_gains(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(12,) kp and kd holding the initial pose while the robot settles."""
        return self._joint_gains(FLIGHT_BANDWIDTH_RADPS, FLIGHT_DAMPING_RATIO, SETTLE_GAIN_FACTOR)

    @property
    def swing_cartesian_gains(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(3,) world x, y, z stiffness, N/m, and damping, N s/m, of a swinging foot's spring-damper."""
        m_eff = float(np.mean(self.leg_inertia_kgm2 / self.stand_leg_length_m ** 2))
        k = m_eff * SWING_BANDWIDTH_RADPS ** 2
        d = 2.0 * SWING_DAMPING_RATIO * m_eff * SWING_BANDWIDTH_RADPS
        return (k, k, k), (d, d, d)

    @property
    def landing_stance_kd(self) -> float:
        """Extra joint damping of the landing's stance legs, N m s/rad."""
        return LANDING_STANCE_KD_FRACTION * float(np.mean(self.flight_gains[1]))


# --- a record of the measured facts (the user cache, jumpcli.cache) ----------------------------------


def _encode(value: object) -> object:
    if isinstance(value, np.ndarray):
        return {"ndarray": value.tolist(), "dtype": value.dtype.str, "shape": list(value.shape)}
    if isinstance(value, LegGeometry):
        return {"LegGeometry": {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, tuple):
        return {"tuple": [_encode(v) for v in value]}
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot record a {type(value).__name__}")


def _decode(value: object) -> object:
    if isinstance(value, dict):
        if "ndarray" in value:
            return np.array(value["ndarray"], dtype=np.dtype(value["dtype"])).reshape(value["shape"])
        if "LegGeometry" in value:
            return LegGeometry(**{k: _decode(v) for k, v in value["LegGeometry"].items()})
        if "tuple" in value:
            return tuple(_decode(v) for v in value["tuple"])
        raise ValueError(f"unknown record {sorted(value)}")
    return value


def params_record(params: RobotParams) -> dict[str, object]:
    """``params`` as JSON types, every number exact (:func:`params_from_record` gives it back)."""
    return {f.name: _encode(getattr(params, f.name)) for f in dataclasses.fields(params)}


def params_from_record(record: dict[str, object]) -> RobotParams:
    """The :class:`RobotParams` of a :func:`params_record`. Raises ValueError, TypeError or KeyError on a
    malformed record (a field missing or unknown, a value of the wrong kind)."""
    if not isinstance(record, dict):
        raise TypeError("a robot record is a mapping")
    names = {f.name for f in dataclasses.fields(RobotParams)}
    if set(record) != names:
        raise KeyError(f"robot record fields {sorted(set(record) ^ names)}")
    return RobotParams(**{k: _decode(v) for k, v in record.items()})
