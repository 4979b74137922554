"""The tuning of the rollout's controllers: gains and limits of settling, swing, flight and landing, and the
phase limits (not user options; recorded in the rollout file). Fields left at None are the robot's,
set by :meth:`TrackTuning.resolved` from :class:`jumpcli.robots.params.RobotParams`' rules. The defaults the
planner must predict the flight by (its tuck time, the landing pose's capture gain and friction fraction) are
:mod:`jumpcli.robots.flight_legs`' constants, which the planner reads too."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from jumpcli.constants import N_FEET, N_JOINTS, SETTLED_AFTER_S
from jumpcli.robots.flight_legs import FLIGHT_TUCK_S, LANDING_CAPTURE_GAIN, LANDING_FRICTION_FRACTION
from jumpcli.robots.params import RobotParams


@dataclass(frozen=True)
class TrackTuning:
    """Gains and phase limits of the rollout (not user options; recorded in the rollout file).

    Joint PD gains are per joint, N m/rad and N m s/rad: 3 numbers (abduction, hip, knee, the same on
    every leg) or 12 (leg-major). Durations in s. The fields left at None are the robot's, by the rules
    of :class:`jumpcli.robots.params.RobotParams` (:meth:`resolved`): the joint gains at a fixed bandwidth on
    each leg's reflected inertia, the lengths from its leg, the landing's force cap from its torque
    limits; a rollout records the resolved values.

    Attributes:
        settle_kp, settle_kd: holding the initial pose (with static feed-forward torques).
        settle_min_s, settle_max_s: settling lasts at least / at most this long; in between it
            ends once the COM speed is under ``still_speed_mps`` and the trunk's rate under
            ``still_omega_radps``.
        swing_kp, swing_kd: a takeoff leg not in stance, toward its planned foothold.
        flight_kp, flight_kd: joint PD of the legs in the air (flight, and landing legs not
            yet down).
        retract_length_m, retract_s: after the plan's end the legs in the air pull their
            feet in to this hip-to-foot length, and hold that for ``retract_s`` of flight.
        flight_edge_tuck_height_m, flight_edge_lookahead_s: a foot over ground higher than the
            landing spot (a hurdle, the platform a jump leaves), or over it within the
            look-ahead of the COM's travel, is pulled in to this hip-to-foot length; a flight
            that crosses such ground pulls every leg in, from liftoff on.
        flight_tuck_s: how long the flight PD takes to pull a leg in (the planner's clearance
            check counts the feet at full depth until then).
        flight_arrive_fraction: in flight the legs blend from the stand pose (the planned
            rotation's rigid body) into the landing pose, arriving when this fraction of the
            planned flight has passed (by the predicted time to touchdown): half, so that the
            trunk's reaction to their swing (a lateral capture step rolls it by tens of degrees)
            is over, and re-levelled for, well before the feet meet the ground. Measured: a
            blend over the last 0.2 s left the study's lateral jumps landing 5 % short.
        flight_level_fraction: how much of the predicted touchdown tilt the landing legs take
            out (0: legs perpendicular to the trunk, 1: along world vertical, where they
            support the robot; the trunk's reaction to the swing is left to the landing).
        landing_capture_gain: the capture point of the COM's horizontal velocity at the landing
            height is this times ``v sqrt(h / g)`` (where a foot stops a linear inverted pendulum
            over it); the landing feet step from their stand spots by the least that brings it
            inside the stance's footprint (the box of the stand feet about the COM, per horizontal
            axis, shrunk by ``landing_friction_fraction``: a capture point within the support
            polygon is capturable, and the centre of pressure keeps the margin the forces keep
            inside friction), no further than the landing leg length reaches at that height.
            Stepping the feet's centroid onto it instead swung the legs further than needed: the
            swing rolled the Go1's light trunk into its abduction stops and a foot touched down
            early (the 40-jump study 6.65 % -> 2.70 %). Without the margin two of the Mini
            Cheetah's open-loop lateral jumps toppled after touchdown.
        landing_com_height_m: the feet reach this far below the COM while falling; None:
            the plan's standing height, so that touchdown comes at the plan's touchdown COM
            height and the landing error compares like with like.
        landing_leg_length_m: no leg reaches further than this (hip to foot) at touchdown:
            a straight leg meets the ground stiffly.
        landing_reach_depth_m: after touchdown a leg not yet down reaches this far below
            the terrain under its stand spot.
        landing_kp_z, landing_kd_z, landing_accel_max_mps2: the COM height spring-damper
            after touchdown (1/s^2, 1/s) and the largest upward acceleration it asks.
        landing_kp_xy, landing_kd_xy: the horizontal COM: drawn to the feet's centroid once
            three feet are down, its velocity braked (1/s^2, 1/s).
        landing_kp_rot, landing_kd_rot: the trunk levelled at its heading, its rate damped.
        landing_torque_weight: weight of the torque rows against the force rows (1/m) when
            the wrench is shared among the feet.
        landing_force_reg: regularisation of the feet's forces in that fit.
        landing_force_max_n: cap on each foot's normal force.
        landing_friction_fraction: the fit's friction pyramid is this fraction of the
            motion's mu (inscribed in MuJoCo's friction cone, with margin); the capture step's
            footprint is shrunk by it too (``landing_capture_gain``).
        landing_stance_kd: joint damping added to the stance legs' torques, N m s/rad.
        takeoff_swing_height_m, takeoff_swing_probe_m: a foot the plan has in swing during
            takeoff (a running takeoff) clears the ground by this bump on its way to its
            planned foothold, then reaches this far below it until it touches.
        takeoff_contact_gap_m: a foot the plan has down that is seen off the ground but no higher than
            this above its planned foothold still pushes (:class:`jumpcli.control.takeoff_phase.TakeoffPhase`):
            well within the depth MuJoCo's soft contact lets a standing foot sink (a Go1's 1.3 mm at its stand
            keyframe), so at the ground as far as the contact resolves (0.5 and 2 mm made the same bundled
            landings; a foot that flickers off is seen 0-0.2 mm up).
        takeoff_swing_kp, takeoff_swing_kd: world x, y, z spring-damper of such a foot, N/m
            and N s/m (the locomotion controller's swing gains).
        takeoff_overrun_s: the takeoff phase gives up this long after the plan's end (the
            plan's last sample is held meanwhile).
        flight_max_s: the longest flight before the rollout stops waiting for touchdown.
        landing_s: how long the landing phase runs (>= SETTLED_AFTER_S).
        centroidal_omega: the controller sees the whole robot's average angular velocity
            (True) or the trunk's (False).
        estimate_accel_std_mps2: under observation noise the controllers see a Kalman estimate of
            the COM's position and velocity (:mod:`jumpcli.run.estimate`) whose process model is the
            ground force the phases command; this is that model's error as a white acceleration,
            m/s^2 (standard deviation per axis). Measured noise-free on the bundled static motions
            (commanded force / nominal mass + g against the simulated COM's acceleration): RMS
            0.3-1.0 m/s^2 per axis over the takeoffs, 1-5 over the landings (the touchdown's impact),
            under 0.1 in flight but where a foot scrapes an edge; 2 m/s^2 covers the takeoffs with
            the margin a model error that is not white needs, and lets the landing's impact
            through within a few ticks.
    """

    settle_kp: tuple[float, ...] | None = None
    settle_kd: tuple[float, ...] | None = None
    settle_min_s: float = 0.5
    settle_max_s: float = 1.5
    still_speed_mps: float = 2e-3
    still_omega_radps: float = 1e-2
    swing_kp: tuple[float, ...] | None = None
    swing_kd: tuple[float, ...] | None = None
    flight_kp: tuple[float, ...] | None = None
    flight_kd: tuple[float, ...] | None = None
    retract_length_m: float | None = None
    retract_s: float = 0.06
    flight_edge_tuck_height_m: float | None = None
    flight_edge_lookahead_s: float = 0.08
    flight_tuck_s: float = FLIGHT_TUCK_S
    flight_level_fraction: float = 1.0
    flight_arrive_fraction: float = 0.5
    landing_capture_gain: float = LANDING_CAPTURE_GAIN
    landing_com_height_m: float | None = None
    landing_leg_length_m: float | None = None
    landing_reach_depth_m: float = 0.02
    landing_kp_z: float = 80.0
    landing_kd_z: float = 14.0
    landing_accel_max_mps2: float = 30.0
    landing_kp_xy: float = 20.0
    landing_kd_xy: float = 8.0
    landing_kp_rot: float = 150.0
    landing_kd_rot: float = 20.0
    landing_torque_weight: float = 5.0
    landing_force_reg: float = 1e-3
    landing_force_max_n: float | None = None
    landing_friction_fraction: float = LANDING_FRICTION_FRACTION
    landing_stance_kd: float | None = None
    takeoff_swing_height_m: float | None = None
    takeoff_swing_probe_m: float = 0.02
    takeoff_contact_gap_m: float = 0.0005
    takeoff_swing_kp: tuple[float, float, float] | None = None
    takeoff_swing_kd: tuple[float, float, float] | None = None
    takeoff_overrun_s: float = 0.06
    flight_max_s: float = 1.5
    landing_s: float = 1.2
    centroidal_omega: bool = True
    estimate_accel_std_mps2: float = 2.0

    def __post_init__(self) -> None:
        if self.landing_s < SETTLED_AFTER_S:
            raise ValueError(f"landing_s must be >= {SETTLED_AFTER_S} s")

    def resolved(self, robot: RobotParams) -> "TrackTuning":
        """This tuning with every field left at None set by ``robot``'s rules (:class:`jumpcli.robots.params.RobotParams`)."""
        flight_kp, flight_kd = robot.flight_gains
        settle_kp, settle_kd = robot.settle_gains
        swing_kp, swing_kd = robot.swing_cartesian_gains
        rules: dict[str, Any] = {
            "settle_kp": settle_kp, "settle_kd": settle_kd, "swing_kp": flight_kp, "swing_kd": flight_kd,
            "flight_kp": flight_kp, "flight_kd": flight_kd, "retract_length_m": robot.retract_length_m,
            "flight_edge_tuck_height_m": robot.tuck_length_m, "landing_leg_length_m": robot.landing_leg_length_m,
            "landing_force_max_n": robot.landing_force_max_n, "landing_stance_kd": robot.landing_stance_kd,
            "takeoff_swing_height_m": robot.takeoff_swing_height_m, "takeoff_swing_kp": swing_kp,
            "takeoff_swing_kd": swing_kd}
        missing = {k: v for k, v in rules.items() if getattr(self, k) is None}
        return dataclasses.replace(self, **missing) if missing else self

    def gains(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(12,) kp and kd of ``name`` ("settle", "swing", "flight"), leg-major (a resolved tuning's)."""
        out = []
        for part in ("kp", "kd"):
            value = getattr(self, f"{name}_{part}")
            if value is None:
                raise ValueError(f"TrackTuning.{name}_{part} is the robot's: resolve the tuning first")
            arr = np.asarray(value, dtype=float)
            out.append(np.tile(arr, N_FEET) if arr.shape == (3,) else arr.reshape(N_JOINTS))
        return out[0], out[1]

    def as_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
