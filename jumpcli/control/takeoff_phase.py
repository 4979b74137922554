"""Takeoff: the plan's ground forces realised on the robot until liftoff (docs/method.md sections 4-5).

The plan's t = 0 is the phase's first tick. Every tick the force controller (VBOC, open loop or a
plugin's: :mod:`jumpcli.control.takeoff`, :mod:`jumpcli.control.plugins`) reads the state seen and
returns ground forces; a force-to-torque mapping (:data:`TORQUE_MAPPINGS`) turns them into joint
torques for the feet both planned and seen in stance; any other leg swings (:class:`TakeoffSwing`
in a running takeoff, else joint PD toward its planned foothold). After the plan's end a leg still
down goes limp and the others pull their feet in (:class:`jumpcli.control.flight.LegRetraction`).
Over at **liftoff**: the first tick no foot is seen in contact once the liftoff gate is open
(:meth:`TakeoffPhase.liftoff_gate_open`); or, as a guard, ``takeoff_overrun_s`` after the plan's end.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Callable

import numpy as np

from jumpcli.constants import N_FEET, N_JOINTS
from jumpcli.control.flight import LegRetraction
from jumpcli.control.phase import Observation, PhaseEnd
from jumpcli.control.takeoff import Controller, ForceCommand, TrackingState
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan.planner import Plan
from jumpcli.plan.trajopt import abduction_bound_binds
from jumpcli.robots.params import RobotParams
from jumpcli.sim.simulation import ALL_FEET_BITS, FOOT_MASKS, MeasuredState, Simulation, foot_bits

__all__ = ["TORQUE_MAPPINGS", "TakeoffPhase", "TakeoffSwing", "TakeoffTick", "pulls_legs_in"]

_NO_FORCE = np.zeros((N_FEET, 3))
_NO_FORCE.flags.writeable = False
def _torques_inverse_dynamics(sim: Simulation, forces_world_n: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """Whole-body inverse dynamics with the commanded contact forces (legs' own dynamics paid for):
    :meth:`jumpcli.sim.simulation.Simulation.inverse_dynamics_torques`, its system formed and solved by its legs in
    one compiled call on MuJoCo's inputs (:func:`jumpcli.control.kernels.inverse_dynamics_tau_by_legs`, the same
    numbers); the method itself where that has no answer (a singular block or a non-finite system: its whole system,
    by LU or least squares)."""
    kernels = _kernels()
    forces = np.asarray(forces_world_n, dtype=float)
    stance = np.asarray(stance, dtype=bool)
    tau = np.empty(N_JOINTS)
    status = kernels.inverse_dynamics_tau_by_legs(*sim.inverse_dynamics_inputs(), forces, stance, tau)
    return tau if status == kernels.OK else sim.inverse_dynamics_torques(forces, stance)


@functools.cache
def _kernels() -> ModuleType:
    """:mod:`jumpcli.control.kernels`, imported on the first takeoff tick (numba is the tracking path's alone)."""
    from jumpcli.control import kernels

    return kernels


def _torques_jacobian_transpose(sim: Simulation, forces_world_n: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """``tau = bias - sum_i J_i^T f_i`` over stance feet (leg gravity and Coriolis compensated)."""
    f = np.where(np.asarray(stance, dtype=bool)[:, None], forces_world_n, 0.0)
    return sim.gravity_coriolis_torques() - np.einsum("kij,ki->j", sim.foot_jacobians_world(), f)


# Force-to-torque mapping registry: name -> f(sim, forces (4, 3) world N, stance (4,)) -> (12,) N m.
TORQUE_MAPPINGS: dict[str, Callable[[Simulation, np.ndarray, np.ndarray], np.ndarray]] = {
    "inverse-dynamics": _torques_inverse_dynamics,
    "jacobian-transpose": _torques_jacobian_transpose,
}


class TakeoffSwing:
    """The takeoff legs that are not pushing, in a plan with feet in swing (a running takeoff; a static one has none).

    A foot planned in swing that the plan puts down again later follows an arc from where
    it lifted (measured at the first tick of its swing) to its planned foothold, arriving at
    the planned touchdown: smoothstep in x and y, a ``takeoff_swing_height_m`` bump in z (up as a half sine, down
    from the apex as a smoothstep, so that the arc itself arrives with no vertical speed: a sine all the way down arrived
    at ``pi h / span``, 2 m/s on a Go1 pronk's 0.1 s flight, and its feet struck the ground with an impulse the plan
    does not have: 10 N s where it had 3.5, the crouch cut short, the liftoff 0.1-0.4 m/s short upward). The tracked
    foot lags the arc and still comes down moving: on Go1 pronks run at 0.8-1.2 m/s over wide gaps the feet
    struck 2-3 ticks early.
    A foot planned down but not in contact yet (late) reaches ``takeoff_swing_probe_m``
    below its foothold. Both by a world-frame spring-damper on the foot (``J^T`` of
    ``takeoff_swing_kp``, ``takeoff_swing_kd``, the arc's velocity fed forward) plus the
    leg's own gravity and Coriolis torques: a leg has 0.2 s to swing ~0.3 m, which joint PD
    at the static swing gains does not follow. A foot the plan does not put down again pulls
    its leg in under joint PD and holds it: along its hip-to-foot line (as it points at the lift) to
    ``retract_length_m``, or shorter where the plan's trunk still crouches lower, so that the leg fits
    under the lowest the plan puts its hip for the rest of the takeoff with its foot no lower than
    where it lifted. (A trot's trailing pair lifts as the COM sinks into the last push: a 1.3 m/s trot
    over a 0.75 m gap crouches the hips to 0.15 m, where a leg pulled in to 0.2 m drags its foot and
    carries up to 48 N the plan does not have.) While the ground still holds such a foot (seen down), the joint
    PD's pull-in acts only through the upward part of the foot force it would make: the leg neither drags the foot
    along the ground nor presses it in. (Pulled in whole from a loaded stance, a Go1 bound's front feet stayed down
    ~40 ms past the plan's lift and were pushed back along the ground: 0.7-3.1 N s of braking the plan does not
    have, the liftoff up to 0.37 m/s short forward.)

    Args:
        plan: the plan tracked.
        tuning: a resolved :class:`jumpcli.control.tuning.TrackTuning`.
        hip_pos_body_m: (4, 3) the hips relative to the COM, body frame, m (the robot's
            ``hip_pos_body_m``).
        foot_radius_m: the feet's sphere radius, m.
    """

    def __init__(self, plan: Plan, tuning: TrackTuning, hip_pos_body_m: np.ndarray, foot_radius_m: float) -> None:
        tr = plan.tracking
        c = np.asarray(tr.contact, dtype=bool)
        self.tr, self.tuning = tr, tuning
        self.any = bool((~c).any())
        self.foot_radius_m = float(foot_radius_m)
        self.hip_pos_body_m = np.asarray(hip_pos_body_m, dtype=float)
        M = len(tr.t_s)
        # Per sample and foot: the lowest the plan puts that hip (world z, m) from then to the plan's end.
        hip_z = tr.com_pos_m[:, 2:3] + np.einsum("kj,nj->kn", tr.R[:, 2, :], self.hip_pos_body_m)
        self.lowest_hip_z_m = np.minimum.accumulate(hip_z[::-1], axis=0)[::-1]
        # Per sample and foot in swing: the sample of its next planned touchdown (-1: none).
        nxt = np.full((M, N_FEET), -1, dtype=np.int64)
        for i in range(N_FEET):
            upcoming = -1
            for k in range(M - 1, -1, -1):
                if c[k, i] and (k == 0 or not c[k - 1, i]):
                    upcoming = k
                nxt[k, i] = upcoming if not c[k, i] else -1
        self.next_td = nxt
        self.kp = np.asarray(tuning.takeoff_swing_kp, dtype=float)
        self.kd = np.asarray(tuning.takeoff_swing_kd, dtype=float)
        # What the compiled tick (kernels.takeoff_swing_torques) reads of the plan and the tuning.
        self._plan_tables = (np.ascontiguousarray(c), np.ascontiguousarray(nxt),
                             np.ascontiguousarray(tr.feet_m, dtype=float))
        self._numbers = np.array([tuning.takeoff_swing_height_m, tuning.takeoff_swing_probe_m])
        # Carried between ticks: per foot the sample its swing started (-1: none) and its lift point, world, m;
        # the joint targets (12,) of the legs pulled in for good, and which legs have theirs.
        self._start_k = np.full(N_FEET, -1, dtype=np.int64)
        self._start_p = np.zeros((N_FEET, 3))
        self._retract_q = np.zeros(N_JOINTS)
        self._has_retract = np.zeros(N_FEET, dtype=bool)
        self._sim_inputs: tuple | None = None      # (sim, what the compiled tick reads of it), at the first tick

    def reset(self) -> None:
        self._start_k[:] = -1
        self._has_retract[:] = False

    def _retract_length_m(self, ms: MeasuredState, k: int, i: int, lift_point_m: np.ndarray) -> float:
        """The hip-to-foot-centre length foot ``i``, lifting for good at sample ``k`` from ``lift_point_m``
        (its sphere's bottom, world, m), pulls in to (see the class docstring), m."""
        r = self.foot_radius_m
        # Room for the leg (hip to foot centre) under the lowest hip, its foot no lower than at the lift.
        room_m = float(self.lowest_hip_z_m[k, i]) - (float(lift_point_m[2]) + r)
        # The leg is pulled in along its hip-to-foot line: the foot's drop below the hip is the length
        # times that line's vertical share (as it points now).
        hip = ms.com_pos_world_m + ms.R_world_body @ self.hip_pos_body_m[i]
        line = hip - ms.foot_pos_world_m[i] - [0.0, 0.0, r]
        share = max(float(line[2]) / max(float(np.linalg.norm(line)), 1e-9), 1e-3)
        return min(self.tuning.retract_length_m, room_m / share)

    def torques(self, sim: Simulation, ms: MeasuredState, k: int, swing: np.ndarray, kp_joint: np.ndarray,
                kd_joint: np.ndarray) -> np.ndarray:
        """(12,) torques for the legs in ``swing`` (4,) at plan sample ``k`` (the other legs' entries are 0).

        One compiled call (:func:`jumpcli.control.kernels.takeoff_swing_torques`: the class docstring's rules,
        the arithmetic of numpy's of before in its order) but for a leg pulling in for good on its first tick (its
        joint targets are made then) or while the ground still holds its foot: those by :meth:`_retract_torques`."""
        kn = _kernels()
        inputs = self._sim_inputs
        if inputs is None or inputs[0] is not sim:
            t = sim.foot_jacobian_tables()
            qvel, trunk = sim.trunk_motion_views()
            inputs = self._sim_inputs = (sim, (t.cdof, t.subtree_com, t.geom_xpos, t.foot_geom, t.foot_root,
                                               t.foot_radius_m, t.leg_dofs), sim.joint_bias_view(), qvel, trunk)
        _, tables, bias, qvel, trunk = inputs
        contact, next_td, feet_m = self._plan_tables
        tau = np.empty(N_JOINTS)
        left = kn.takeoff_swing_torques(k, swing, contact, next_td, feet_m, self.tr.ctrl_dt_s, self._numbers,
                                        self._start_k, self._start_p, self._retract_q, self._has_retract, tables,
                                        bias, ms.foot_pos_world_m, ms.foot_contact, ms.R_world_body, qvel, trunk,
                                        ms.joint_pos_rad, ms.joint_vel_radps, self.kp, self.kd, kp_joint, kd_joint, tau)
        if left:
            for i in range(N_FEET):
                if left >> i & 1:
                    self._retract_torques(sim, ms, k, i, kp_joint, kd_joint, tau)
        return tau

    def _retract_torques(self, sim: Simulation, ms: MeasuredState, k: int, i: int, kp_joint: np.ndarray,
                         kd_joint: np.ndarray, tau: np.ndarray) -> None:
        """Leg ``i``'s torques into ``tau`` (12,) as it pulls in for good (the plan does not put its foot down again;
        its swing started at the carried sample, :attr:`_start_k`): its joint targets made on the first such tick
        (:meth:`_retract_length_m`), joint PD towards them; while the ground still holds the foot, only the
        upward part of the foot force that PD would make (the horizontal one drags the foot)."""
        cols = slice(3 * i, 3 * i + 3)
        q_joint = ms.joint_pos_rad
        if not self._has_retract[i]:
            length = self._retract_length_m(ms, k, i, self._start_p[i])
            self._retract_q[cols] = sim.leg_retracted(q_joint, length)[cols]
            self._has_retract[i] = True
        pd = kp_joint[cols] * (self._retract_q[cols] - q_joint[cols]) - kd_joint[cols] * ms.joint_vel_radps[cols]
        if ms.foot_contact[i]:
            # Still held by the ground: only the pull's upward part (the horizontal one drags the foot).
            J = sim.foot_jacobians_world()[i][:, cols]
            try:
                f = np.linalg.solve(J.T, pd)
            except np.linalg.LinAlgError:      # a straight leg: the least-squares foot force
                f = np.linalg.lstsq(J.T, pd, rcond=None)[0]
            pd = J.T @ np.array([0.0, 0.0, max(float(f[2]), 0.0)])
        tau[cols] = sim.gravity_coriolis_torques()[cols] + pd


# A running takeoff's last stance group may touch down this much before its planned time.
_EARLY_TOUCHDOWN_S: float = 0.05


def _last_touchdown_sample(plan: Plan) -> int:
    """The plan sample of its last planned touchdown (0 when every stance starts at t = 0, a static takeoff)."""
    c = np.asarray(plan.tracking.contact, dtype=bool)
    starts = c[1:] & ~c[:-1]
    rows = np.flatnonzero(starts.any(axis=1))
    return int(rows[-1]) + 1 if rows.size else 0


@dataclass(frozen=True, eq=False)
class TakeoffTick:
    """What the takeoff did at one tick, for the rollout's record.

    Attributes:
        command: the force controller's :class:`jumpcli.control.takeoff.ForceCommand`.
        R_control_world_body: (3, 3) the trunk rotation the controller was given.
        R_planned_world_body: (3, 3) the plan's rotation at the sample it tracked.
    """

    command: ForceCommand
    R_control_world_body: np.ndarray
    R_planned_world_body: np.ndarray

    @classmethod
    def _of(cls, command: ForceCommand, R_control_world_body: np.ndarray,
            R_planned_world_body: np.ndarray) -> "TakeoffTick":
        """The same as the constructor, without the frozen ``__init__``'s per-field setattr (per tick)."""
        self = object.__new__(cls)
        self.__dict__.update(command=command, R_control_world_body=R_control_world_body,
                             R_planned_world_body=R_planned_world_body)
        return self


def pulls_legs_in(plan: Plan, robot: RobotParams) -> bool:
    """Whether the legs still down at ``plan``'s end are pulled in (hip and knee; the abduction joint limp) rather
    than left limp: a takeoff that turns the robot about its x or z (a barrel roll, a yaw spin) and takes an
    abduction joint to its planned range (:func:`jumpcli.plan.trajopt.abduction_bound_binds`); see
    :class:`TakeoffPhase`."""
    axis = np.abs(np.asarray(plan.reference.axis_body, dtype=float))
    spins = plan.reference.angle_total_rad != 0.0 and int(np.argmax(axis)) in (0, 2)
    return bool(spins and abduction_bound_binds(plan.X, plan.feet_m, plan.reference.contacts,
                                                plan.reference.euler_seq, robot, np.diff(plan.t_knots_s)))


class TakeoffPhase:
    """Takeoff, from the plan's t = 0 to liftoff (a :class:`jumpcli.control.phase.Phase`; see the module docstring).

    Args:
        sim: the simulation (Jacobians, inverse dynamics, joint PD).
        plan: the plan tracked; its t = 0 is :meth:`start`'s tick.
        controller: the force controller (reset at :meth:`start`).
        tuning: a resolved :class:`jumpcli.control.tuning.TrackTuning`.
        to_torques: a :data:`TORQUE_MAPPINGS` value.
        retraction: the legs' targets after the plan's end (shared with the flight).
        robot: the robot's parameters (its hips and feet, for the legs that swing during takeoff).
        handover: called with the plan in use when the takeoff is over (:meth:`plan_in_use`: a controller
            that replans has its own), before the next phase starts: the flight's
            :meth:`jumpcli.control.flight.FlightPhase.use_plan`.

    A plan with feet in swing during takeoff (a running takeoff: trot, bound, pronk) moves them
    along arcs to their planned footholds (:class:`TakeoffSwing`) and lifts off only after its
    last planned touchdown. After each :meth:`torques`, :attr:`last` holds that tick's
    :class:`TakeoffTick`.
    """

    def __init__(self, sim: Simulation, plan: Plan, controller: Controller, tuning: TrackTuning,
                 to_torques: Callable[[Simulation, np.ndarray, np.ndarray], np.ndarray],
                 retraction: LegRetraction, robot: RobotParams,
                 handover: Callable[[Plan], None] | None = None) -> None:
        tr = plan.tracking
        self.plan, self.handover = plan, handover
        dt = tr.ctrl_dt_s
        self.sim, self.tr, self.dt = sim, tr, dt
        self.controller, self.to_torques, self.retraction = controller, to_torques, retraction
        self.last_k = len(tr.t_s) - 1
        self.max_ticks = int(round((float(tr.t_s[-1]) + tuning.takeoff_overrun_s) / dt))
        k_liftoff_from = _last_touchdown_sample(plan)
        # The feet of the plan's last touchdown: liftoff is looked for once one of them is down
        # (or the plan has ended): before, a running takeoff may be between two stance groups.
        self.last_group = (np.asarray(tr.contact[k_liftoff_from], dtype=bool)
                           & ~np.asarray(tr.contact[max(k_liftoff_from - 1, 0)], dtype=bool)) \
            if k_liftoff_from > 0 else None
        early_ticks = int(round(_EARLY_TOUCHDOWN_S / dt))
        # A takeoff lifts off no earlier than halfway through its last stance (a static one's: the whole takeoff):
        # a foot bouncing off the ground at the last touchdown (a pronk's), or feet chattering as they slip early
        # in a push (a gap jump planned for friction 1.5 on ground of 0.5 was seen off the ground for a tick at
        # 0.08 s of 0.24 s and "landed" where it stood), is not the liftoff; the push goes on.
        k_liftoff_gate = k_liftoff_from + (self.last_k - k_liftoff_from) // 2
        self.gate_from = max(k_liftoff_from - early_ticks, k_liftoff_gate)
        self.swing = TakeoffSwing(plan, tuning, robot.hip_pos_body_m, robot.foot_radius_m)
        # After the plan's end the joints a leg still down leaves limp: all three, or, after a barrel roll's or a yaw
        # spin's stance that takes an abduction joint to its range (abduction_bound_binds), its abduction joint alone,
        # its hip and knee pulling the foot off the ground. Such a takeoff's trunk spins over its planted feet faster
        # than the robot turns (jumpcli.robots.params.RobotParams.stance_roll_abduction: a Go1's roll 3.1 times, 35
        # rad/s at liftoff; its yaw 1.12 times, measured with the feet held and the COM still, the legs' share of it
        # turning the front and hind hips sideways opposite ways over the feet), and left limp the legs stood on the
        # ground 10 ms past the plan's end while the trunk's spin drove their abduction joints into the stops, and
        # the feet, held by the ground, took 40 % of the robot's roll rate (a Go1 spinning 180 deg as it jumps 0.45 m
        # sideways: its last feet 4-18 ms past the plan's end, a front leg's joint 4 deg into its stop, and it lifted
        # off rolling at 2 rad/s and fell after its touchdown). Pulled in, they are up 4 ms after the plan's end (that
        # Go1 lands) and the stops, reached in flight, only share the roll between the trunk and the legs. (A sideways push, not turning the robot, and a
        # flip, whose pitch does not turn the abduction joints, are left as they were: a push's joints turn with the
        # legs' lean, slowly past the plan's end.)
        self.limp_down = np.ones(N_JOINTS, dtype=bool)
        if pulls_legs_in(plan, robot):
            self.limp_down[1::3] = self.limp_down[2::3] = False
        self.kp_swing, self.kd_swing = tuning.gains("swing")
        self.probe_m = np.array([0.0, 0.0, tuning.takeoff_swing_probe_m])
        self.contact_gap_m = tuning.takeoff_contact_gap_m
        self.share_n = robot.weight_n / N_FEET
        self.was_down = 0          # the feet the last tick took as down (seen or at the ground), as bits (_bits)
        # Per plan sample, as bits: the feet planned down, and those the plan loads with at least a weight share.
        self._planned_bits = [foot_bits(c) for c in np.asarray(tr.contact, dtype=bool)]
        self._loaded_bits = [foot_bits(f[:, 2] >= self.share_n) for f in np.asarray(tr.forces_n, dtype=float)]
        self.kp_flight, self.kd_flight = tuning.gains("flight")
        self.start_tick = -1
        self.seen_last_down: int | None = None   # the tick the plan's last touchdown was seen (it may lift off)
        self.last: TakeoffTick | None = None
        # The ground forces (4, 3) the last torques ask for (jumpcli.control.phase.Phase): the commanded forces of the
        # feet pushing; none once the plan has lifted off (the legs down go limp).
        self.foot_forces_world_n: np.ndarray | None = None

    def prepare(self, obs: Observation) -> None:
        """Warm the first tick's path on the state seen ``obs``, changing nothing (the loop calls it in the
        settle ticks after which the takeoff may start): the force controller's :meth:`warm_up` if it has one
        (:meth:`jumpcli.control.takeoff.VBOCController.warm_up`) and the torque mapping of its answer, dropped."""
        warm_up = getattr(self.controller, "warm_up", None)
        if warm_up is None:
            return
        cmd = warm_up(obs.tracking)
        self.to_torques(self.sim, cmd.forces_world_n, FOOT_MASKS[self._planned_bits[0] & foot_bits(obs.state.foot_contact)])

    def start(self, tick: int) -> None:
        self.start_tick = tick
        self.seen_last_down = None
        self.was_down = 0
        self.last = None
        self.controller.reset()
        self.swing.reset()
        self.retraction.reset()

    def liftoff_gate_open(self, tick: int, foot_contact: np.ndarray) -> bool:
        """Whether a liftoff may be taken from ``tick`` on, given the (4,) feet in contact then.

        Once the plan has ended; before, from halfway through the last stance (a static takeoff's: the
        whole takeoff), in a running takeoff once a foot of the plan's last touchdown is down too, no
        earlier than :data:`_EARLY_TOUCHDOWN_S` before it.
        """
        k_now = tick - self.start_tick
        return (k_now > self.last_k
                or (k_now >= self.gate_from
                    and (self.last_group is None or bool((foot_contact & self.last_group).any()))))

    def plan_in_use(self) -> Plan:
        """The plan the force controller tracks now: its ``active_plan`` (a controller that replans,
        :class:`jumpcli.control.replan.ReplanningVBOC`), else the phase's plan."""
        active = getattr(self.controller, "active_plan", None)
        return active if isinstance(active, Plan) else self.plan

    def over(self, tick: int, obs: Observation) -> PhaseEnd | None:
        end = self._over(tick, obs)
        if end is not None and self.handover is not None:
            self.handover(self.plan_in_use())
        return end

    def _over(self, tick: int, obs: Observation) -> PhaseEnd | None:
        seen = obs.state
        if self.seen_last_down is None and self.liftoff_gate_open(tick, seen.foot_contact):
            self.seen_last_down = tick
        if self.seen_last_down is not None and foot_bits(seen.foot_contact) == 0:
            return PhaseEnd("liftoff")
        if tick - self.start_tick > self.max_ticks:
            return PhaseEnd("takeoff_overrun_s", note="takeoff: no liftoff by the end of the plan + takeoff_overrun_s")
        return None

    def torques(self, tick: int, obs: Observation) -> np.ndarray:
        sim, tr, dt = self.sim, self.tr, self.dt
        seen = obs.state
        t_plan = (tick - self.start_tick) * dt
        k = min(max(int(math.floor(t_plan / dt + 0.5)), 0), self.last_k)
        view = obs.tracking
        if self.swing.any:
            # A running takeoff: a foot not pushing (planned in swing, or not down yet)
            # is on its way to its planned foothold; the controller's error model keeps
            # feet put (dp_i' = 0), so it sees the foot there rather than a foothold
            # error it cannot act on.
            down = tr.contact[k] & view.foot_contact
            if not down.all():
                # dataclasses.replace's state (that field checked and frozen as a copy), without its per-field
                # __init__ and checks of the fields shared (~15 us a tick).
                view = TrackingState._of_frozen(("foot_pos_world_m",), **{**view.__dict__, "foot_pos_world_m": np.where(
                    down[:, None], view.foot_pos_world_m, tr.feet_m[k])})
        seen_down = foot_bits(seen.foot_contact)
        planned = self._planned_bits[k]
        if k < self.last_k and not self.swing.any:
            # A foot the plan has down, seen up but still at its foothold, keeps pushing. Pushing hard while its legs
            # twist under a spinning trunk, a foot can hover at zero depth in MuJoCo's soft contact and be seen off
            # the ground for a tick: taken as lifted, it left the QP and swung to its probe target, torques at the
            # limits, and never came back. A Go1's 188 deg spin 0.24 m away lost the push of a pair of feet 30-50 ms
            # before the plan's liftoff, left 0.5 m/s short upward and landed 25 % off; pushing on, 9 %.
            # Only a foot seen down the tick before (one on its way to its foothold pushes once it touches), and one
            # the plan presses down with at least its share of the robot's weight: a foot the plan barely loads (the
            # leading pair of a Go1's 0.5 m sideways jump, 10 N) may well be lifting, and held down its abduction
            # joint went on into its stop.
            # (Every foot the plan has down seen down, the common tick: nothing to add.)
            if planned & ~seen_down:
                at_ground = foot_bits(seen.foot_pos_world_m[:, 2] - tr.feet_m[k][:, 2] <= self.contact_gap_m)
                seen_down |= planned & self.was_down & at_ground & self._loaded_bits[k]
                if seen_down != foot_bits(view.foot_contact):
                    view = dataclasses.replace(view, foot_contact=FOOT_MASKS[seen_down])
            self.was_down = seen_down
        cmd: ForceCommand = self.controller.command(t_plan, view)
        if k < self.last_k:
            stance_bits = planned & seen_down
            stance = FOOT_MASKS[stance_bits]
            tau = self.to_torques(sim, cmd.forces_world_n, stance)
            if stance_bits == ALL_FEET_BITS:
                # Every foot pushes: the commanded forces themselves (the channel copies what it keeps).
                self.foot_forces_world_n = cmd.forces_world_n
            else:
                self.foot_forces_world_n = np.where(stance[:, None], cmd.forces_world_n, 0.0)
                swing = np.repeat(~stance, 3)
                if self.swing.any:
                    pd = self.swing.torques(sim, seen, k, ~stance, self.kp_flight, self.kd_flight)
                else:
                    # A foot planned down but seen up (lifted by a push) reaches for the ground below its
                    # foothold, as a late foot of a running takeoff does (TakeoffSwing).
                    q_swing, _ = sim.leg_inverse_kinematics(tr.feet_m[k] - self.probe_m)
                    pd = sim.gravity_coriolis_torques() + sim.joint_pd(q_swing, self.kp_swing, self.kd_swing)
                tau = np.where(swing, pd, tau)
        else:
            tau = self._plan_end_torques(seen, self.retraction.targets(tick, seen))
            self.foot_forces_world_n = _NO_FORCE
        self.last = TakeoffTick._of(cmd, view.R_world_body, tr.R[k])
        return tau

    def _plan_end_torques(self, seen: MeasuredState, targets_rad: np.ndarray) -> np.ndarray:
        """(12,) the torques once the plan has lifted off, the legs' targets ``targets_rad`` (12,) (the retraction's).

        Stop pushing. A leg still down goes limp (only its own weight and inertia compensated) so that the
        ground neither pushes nor drags it (but for its hip and knee after a stance at the abduction range:
        limp_down); a leg that is up pulls its foot in along its line."""
        pd = self.sim.joint_pd(targets_rad, self.kp_flight, self.kd_flight)
        return np.where(np.repeat(seen.foot_contact, 3) & self.limp_down, self.sim.gravity_coriolis_torques(), pd)

    def after_tick(self, tick: int, obs: Observation) -> None:
        """Called by the loop after each takeoff tick's torques, untimed: before the plan's last sample, whose tick
        fixes the legs' retraction (:class:`jumpcli.control.flight.LegRetraction`), that tick's path runs once on
        this tick's state, its answer dropped, so that its code is in the caches (cold, the retraction's numpy
        calls cost that tick ~150 us more than an ordinary one)."""
        if tick - self.start_tick == self.last_k - 1:
            self._plan_end_torques(obs.state, self.retraction.preview(obs.state))
