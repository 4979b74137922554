"""The simulated robot: :class:`Simulation` (torque steps, the measured state, Jacobians, contact forces,
inverse dynamics) on a terrain."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from jumpcli.constants import CTRL_DT_S, N_FEET, N_JOINTS
from jumpcli.errors import SimulationError
from jumpcli.robots.description import RobotDescription, default_robot
from jumpcli.robots.kinematics import LegGeometry
from jumpcli.plan.terrain import Gap, Terrain
from jumpcli.sim.scene import NOMINAL_ROBOT, RobotVariant, ELLIPTIC_CONE, build_scene_xml, compile_scene_xml
from jumpcli.sim.ids import CONTACT_ROBOT, CONTACT_TERRAIN, RobotIds, all_finite, as_slice, contact_points_world
from jumpcli.sim.scene import DEFAULT_FRICTION_MU
from jumpcli.sim.measure import leg_geometry

_DIVERGENCE_WARNINGS: tuple[mujoco.mjtWarning, ...] = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)
# A terrain contact whose normal is further than this from vertical (|n_z| below the cosine)
# touches a box's or a ground slab's side or rim, not its top: a platform's edge, a gap's wall.
# On a face MuJoCo's box contacts have exactly vertical normals; 10 deg leaves rounding room.
EDGE_NORMAL_TILT_MIN_DEG: float = 10.0



# The (4,) bool foot masks by their bits (foot i: bit i), read-only, and a mask's bits by its bytes: a tick's tests
# on the feet are int operations (numpy's reductions and logic on 4 bools cost ~1-1.5 us each, several a tick), and
# MeasuredState.foot_contact is one of them, shared by the states.
FOOT_MASKS: tuple[np.ndarray, ...] = tuple(np.array([(bits >> i) & 1 == 1 for i in range(N_FEET)])
                                           for bits in range(1 << N_FEET))
for _mask in FOOT_MASKS:
    _mask.flags.writeable = False
_FOOT_BITS: dict[bytes, int] = {mask.tobytes(): bits for bits, mask in enumerate(FOOT_MASKS)}
# The masks themselves by identity (they live as long as the module, so no other object takes their ids): a
# state's contact flags are one of them, and the lookup by id costs ~0.25 us where the bytes' costs ~0.65 us
# (two or three a takeoff tick).
_FOOT_BITS_BY_ID: dict[int, int] = {id(mask): bits for bits, mask in enumerate(FOOT_MASKS)}
ALL_FEET_BITS: int = (1 << N_FEET) - 1


def _eliminate(A: list[list[float]], n: int, m: int) -> bool:
    """Solve in place the n x n system of ``A`` (n rows of n + m floats: the matrix, then m right-hand sides) by
    Gaussian elimination with partial pivoting (the first largest pivot), the answers into its last m columns;
    False when a pivot is 0 (singular). The arithmetic of :func:`jumpcli.control.kernels.eliminate_into`."""
    for c in range(n):
        p, best = c, abs(A[c][c])
        for r in range(c + 1, n):
            v = abs(A[r][c])
            if v > best:
                best, p = v, r
        if best == 0.0:
            return False
        if p != c:
            A[c], A[p] = A[p], A[c]
        Ac = A[c]
        inv = 1.0 / Ac[c]
        for r in range(c + 1, n):
            Ar = A[r]
            fct = Ar[c] * inv
            if fct != 0.0:
                for j in range(c + 1, n + m):
                    Ar[j] -= fct * Ac[j]
    for j in range(n, n + m):
        for r in range(n - 1, -1, -1):
            Ar = A[r]
            s = Ar[j]
            for c in range(r + 1, n):
                s -= Ar[c] * A[c][j]
            Ar[j] = s / Ar[r]
    return True


def foot_bits(mask: np.ndarray) -> int:
    """The bits of a (4,) bool foot mask (foot i: bit i; :data:`FOOT_MASKS` the other way)."""
    bits = _FOOT_BITS_BY_ID.get(id(mask))
    return bits if bits is not None else _FOOT_BITS[np.asarray(mask, dtype=bool).tobytes()]


@dataclass(frozen=True, eq=False)
class MeasuredState:
    """What the robot's sensors would report, world frame unless named otherwise.

    Attributes:
        time_s: simulation time, s.
        com_pos_world_m: (3,) whole-robot COM, m.
        com_vel_world_mps: (3,) whole-robot COM velocity (linear momentum / mass), m/s.
        R_world_body: (3, 3) trunk orientation, body-to-world rotation.
        omega_body_radps: (3,) trunk angular velocity in the body frame, rad/s.
        foot_pos_world_m: (4, 3) foot contact points (sphere bottoms), m.
        joint_pos_rad: (12,) joint angles, the robot file's joint order.
        joint_vel_radps: (12,) joint velocities, rad/s.
        foot_contact: (4,) bool, foot sphere touching the terrain.
        trunk_contact: any robot geom other than a foot (trunk, thigh, shank) touching the terrain.
    """

    time_s: float
    com_pos_world_m: np.ndarray
    com_vel_world_mps: np.ndarray
    R_world_body: np.ndarray
    omega_body_radps: np.ndarray
    foot_pos_world_m: np.ndarray
    joint_pos_rad: np.ndarray
    joint_vel_radps: np.ndarray
    foot_contact: np.ndarray
    trunk_contact: bool

    def __post_init__(self) -> None:
        for name in _MEASURED_ARRAYS:
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


_MEASURED_ARRAYS: tuple[str, ...] = ("com_pos_world_m", "com_vel_world_mps", "R_world_body", "omega_body_radps",
                                     "foot_pos_world_m", "joint_pos_rad", "joint_vel_radps", "foot_contact")


# Simulation.contact_force_snapshot's answer: None (no contact), (contacts, frames (ncon, 9), efc_force (nefc,)),
# or the (4, 3) forces themselves.
ContactForceSnapshot = tuple[list[tuple[int, int, float, int, int, int]], np.ndarray, np.ndarray] | np.ndarray | None


def contact_forces_from_snapshots(snapshots: list[ContactForceSnapshot]) -> np.ndarray:
    """(n, 4, 3) :meth:`Simulation.contact_forces_world` of each of ``n`` ticks from their
    :meth:`Simulation.contact_force_snapshot`, world frame, N: its arithmetic (each contact's normal and
    tangent forces along its frame's axes, summed per foot in MuJoCo's contact order) for every contact of
    every tick in a few numpy operations instead of a Python loop per tick."""
    out = np.zeros((len(snapshots), N_FEET, 3))
    ticks: list[int] = []
    feet: list[int] = []
    signs: list[float] = []
    frame_rows: list[int] = []
    efc_rows: list[int] = []
    frames: list[np.ndarray] = []
    efcs: list[np.ndarray] = []
    frame_base = efc_base = 0
    for t, snap in enumerate(snapshots):
        if snap is None:
            continue
        if isinstance(snap, np.ndarray):
            out[t] = snap
            continue
        contacts, frame, efc = snap
        for i, k, sign, adr, _, _ in contacts:
            if k >= 0:
                ticks.append(t)
                feet.append(k)
                signs.append(sign)
                frame_rows.append(frame_base + i)
                efc_rows.append(efc_base + adr)
        frames.append(frame)
        efcs.append(efc)
        frame_base += len(frame)
        efc_base += len(efc)
    if ticks:
        axes = np.concatenate(frames)[frame_rows]            # (c, 9): normal, tangent 1, tangent 2, world
        efc_all = np.concatenate(efcs)
        rows = np.asarray(efc_rows)
        sign = np.asarray(signs)
        fn, f1, f2 = ((sign * efc_all[rows + j])[:, None] for j in range(3))
        # Per axis n_j fn + a_j f1 + b_j f2 (contact_forces_world's order), added per foot in contact order.
        np.add.at(out, (np.asarray(ticks), np.asarray(feet)), axes[:, 0:3] * fn + axes[:, 3:6] * f1 + axes[:, 6:9] * f2)
    return out


def _dof_chain(m: mujoco.MjModel, body: int) -> list[int]:
    """The dofs that move ``body``, in the order ``mj_jac`` walks them: from the last dof of the nearest body
    with dofs (``body`` or an ancestor) up ``dof_parentid`` to the root; empty for the world."""
    while body and not m.body_dofnum[body]:
        body = int(m.body_parentid[body])
    chain, dof = [], int(m.body_dofadr[body] + m.body_dofnum[body]) - 1 if body else -1
    while dof >= 0:
        chain.append(dof)
        dof = int(m.dof_parentid[dof])
    return chain


@dataclass(frozen=True, eq=False)
class FootJacobianTables:
    """:meth:`Simulation.foot_jacobian_tables`: what the feet's Jacobians are made of in MuJoCo's data.

    Attributes:
        cdof: (nv, 6) views of MuJoCo's ``cdof`` (each dof's motion, angular then linear, about the
            subtree COMs' frame), ``subtree_com`` (nbody, 3), m, and ``geom_xpos`` (ngeom, 3), m, world.
        foot_geom: (4,) the foot spheres' geom ids; foot_root: (4,) their bodies' root bodies.
        foot_radius_m: the foot spheres' radius, m (the contact point is the sphere's bottom).
        leg_dofs: (4, 3) per foot its leg's joints' dof ids (the robot file's joints 3 k .. 3 k + 2),
            -1 for one off the foot body's chain (its Jacobian column is zero).
    """

    cdof: np.ndarray
    subtree_com: np.ndarray
    geom_xpos: np.ndarray
    foot_geom: np.ndarray
    foot_root: np.ndarray
    foot_radius_m: float
    leg_dofs: np.ndarray


@dataclass(frozen=True)
class ObstacleStrike:
    """A robot geom touching an obstacle of the terrain rather than standing on the ground.

    Attributes:
        part: the robot's part: ``"trunk"``, a body such as ``"HR_shank"`` or ``"FL_thigh"``,
            or a foot, ``"HR_foot"``.
        obstacle: what it touched: ``"hurdle 'name'"`` (any contact), ``"the edge of platform
            'name'"`` (its side or rim, not its top), ``"the wall of gap 'name'"`` (the side of the
            ground at the gap), ``"the floor of gap 'name'"``.
        pos_world_m: (3,) the contact point, world frame, m.
    """

    part: str
    obstacle: str
    pos_world_m: tuple[float, float, float]


class Simulation:
    """The robot on a terrain in MuJoCo, stepped at the control rate with joint torques.

    Attributes:
        model, data: the MuJoCo model and data (read them, but drive through the methods).
        terrain: the terrain the scene was built from.
        sim_dt_s: physics time step, s (the MJCF's).
        ctrl_dt_s: control period, s: one :meth:`step` by default.
        n_substeps: physics steps per control period, ``round(ctrl_dt_s / sim_dt_s)``.
        torque_limit_nm: (12,) motor limits, N m, the robot file's joint order.
        robot: the :class:`jumpcli.robots.description.RobotDescription` simulated.

    The robot starts at the MJCF's stand keyframe; :meth:`reset_to_stand` places it on the
    terrain. After construction, :meth:`reset_to_stand` and :meth:`step`, every derived
    quantity (kinematics, contacts, contact forces) matches the current state.

    The per-tick methods read and write ``data`` through views made at construction (its
    arrays never move): keep ``data`` the object created here. After :meth:`step` MuJoCo's
    acceleration-stage arrays (``qacc``, ``efc_force``, ...) are made only once a contact force is
    asked for (:meth:`contact_forces_world`, :meth:`contact_force_snapshot`, :meth:`complete_forward`).
    """

    def __init__(self, terrain: Terrain | None = None, friction_mu: float = DEFAULT_FRICTION_MU,
                 ctrl_dt_s: float = CTRL_DT_S, *, robot: RobotDescription | None = None,
                 variant: RobotVariant = NOMINAL_ROBOT, scene_xml: str | None = None) -> None:
        """Build the scene of ``robot`` (default: the bundled Mini Cheetah) from ``terrain``,
        ``friction_mu`` and ``variant``, or compile ``scene_xml``.

        With ``scene_xml`` (a string from :func:`build_scene_xml`, e.g. stored in a rollout, with
        ``robot`` the robot it was built for) ``friction_mu`` and ``variant`` are ignored and
        ``terrain`` only serves :meth:`reset_to_stand`.
        """
        self.robot = robot or default_robot()
        self.terrain = terrain if terrain is not None else Terrain()
        self.scene_xml = (scene_xml if scene_xml is not None
                          else build_scene_xml(self.terrain, friction_mu, variant, robot=self.robot))
        self.model = compile_scene_xml(self.scene_xml)
        self.data = mujoco.MjData(self.model)
        self._ids = RobotIds.resolve(self.model, self.robot)
        self.sim_dt_s = float(self.model.opt.timestep)
        self.ctrl_dt_s = float(ctrl_dt_s)
        self.n_substeps = round(self.ctrl_dt_s / self.sim_dt_s)
        if self.n_substeps < 1 or abs(self.n_substeps * self.sim_dt_s - self.ctrl_dt_s) > 1e-9:
            raise SimulationError(f"ctrl_dt_s {ctrl_dt_s} is not a whole number of physics steps "
                                  f"({self.sim_dt_s} s)")
        self.torque_limit_nm = self.model.actuator_ctrlrange[self._ids.actuator, 1].copy()
        self.torque_limit_nm.setflags(write=False)
        self.mass_kg = float(self.model.body_mass[self.model.body_rootid == self._ids.trunk_body].sum())
        self._legs = leg_geometry(self.model, self._ids)
        self._init_buffers()
        # The authored stand keyframe (feet on z = 0 at the origin); reset_to_stand() places
        # the robot on the terrain.
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._ids.stand_key)
        self._forward()

    def _init_buffers(self) -> None:
        """Views into MuJoCo's arrays, index tables and scratch arrays of the per-tick methods, made once.

        MjData's arrays never move, so a view taken now always shows the current values; each
        ``data.<name>`` access, by contrast, builds a new numpy array (about as costly as a small op).
        """
        m, d, ids = self.model, self.data, self._ids
        nv = m.nv
        trunk = ids.trunk_body
        self._neg_torque_limit = -self.torque_limit_nm
        self._foot_body = tuple(int(b) for b in ids.foot_body)
        self._root_dofs = slice(ids.root_dof_adr, ids.root_dof_adr + 6)
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._qfrc_bias, self._qfrc_passive = d.qfrc_bias, d.qfrc_passive
        self._warning_counts = d.warning.number                # (mjNWARNING,) a view as well
        self._ctrl_joints = d.ctrl[ids.actuator_index] if isinstance(ids.actuator_index, slice) else None
        self._trunk_force, self._trunk_torque = d.xfrc_applied[trunk, :3], d.xfrc_applied[trunk, 3:]
        self._com = d.subtree_com[trunk]
        self._com_vel = d.subtree_linvel[trunk]
        self._R_trunk = d.xmat[trunk].reshape(3, 3)
        self._omega = d.qvel[ids.root_dof_adr + 3:ids.root_dof_adr + 6]
        # Joint rows as views when the robot file's joints are a run of the MJCF's, else buffers that
        # _refresh() gathers (per tick, before they are read); the foot centres always gathered (their
        # geoms are spread among the others).
        contiguous = isinstance(ids.joint_qpos_index, slice) and isinstance(ids.joint_dof_index, slice)
        self._joint_pos = d.qpos[ids.joint_qpos_index] if contiguous else np.zeros(N_JOINTS)
        self._joint_vel = d.qvel[ids.joint_dof_index] if contiguous else np.zeros(N_JOINTS)
        self._joint_bias = d.qfrc_bias[ids.joint_dof_index] if contiguous else np.zeros(N_JOINTS)
        self._gathered = () if contiguous else ((self._joint_pos, d.qpos, ids.joint_qpos_adr),
                                                (self._joint_vel, d.qvel, ids.joint_dof_adr),
                                                (self._joint_bias, d.qfrc_bias, ids.joint_dof_adr))
        self._foot_geom = ids.foot_geom
        self._geom_xpos = d.geom_xpos
        self._foot_centres = np.zeros((N_FEET, 3))
        self._angmom = d.subtree_angmom[trunk]
        # The robot's bodies (its tree under the trunk) are one run of body ids; their cinert rows.
        tree = as_slice(np.flatnonzero(m.body_rootid == trunk), "robot's bodies")
        self._cinert_tree = d.cinert[tree]
        self._ones_tree = np.ones(tree.stop - tree.start)
        self._centroidal_inputs = (self._ones_tree, self._cinert_tree, self._angmom, self._R_trunk)
        self._geom_body_name = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(b)) or f"body{int(b)}"
                                     for b in m.geom_bodyid)
        # obstacle_strikes(): per robot geom its part's name, per terrain geom that can be struck its
        # kind ("hurdle", "platform", "slab": ground beside a gap, "floor": the gap's bottom) and name.
        legs = self.robot.leg_names
        self._part_name = tuple(f"{legs[role]}_foot" if role >= 0 else self._geom_body_name[g]
                                for g, role in enumerate(ids.contact_role))
        self._obstacle_geom: dict[int, tuple[str, str]] = {}
        for g in np.flatnonzero(ids.terrain_geom).tolist():
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if name.startswith("terrain_box_"):
                index = int(name.split("_")[2])
                box = self.terrain.boxes[index] if index < len(self.terrain.boxes) else None
                self._obstacle_geom[g] = (box.kind, box.name) if box is not None else ("platform", name)
            elif name.startswith("ground_slab_"):
                self._obstacle_geom[g] = ("slab", name)
            elif name == "ground" and self.terrain.gaps:
                self._obstacle_geom[g] = ("floor", name)
        self._edge_normal_z_max = math.cos(math.radians(EDGE_NORMAL_TILT_MIN_DEG))
        # Scratch buffers, and views into them.
        self._foot_offset = np.array([0.0, 0.0, ids.foot_radius_m])
        self._points = np.zeros((N_FEET, 3))           # foot contact points, world
        self._point_rows = tuple(self._points)
        self._jac = np.zeros((N_FEET, 3, nv))          # their Jacobians
        self._jac_blocks = tuple(self._jac)
        self._jac_rows = self._jac.reshape(3 * N_FEET, nv)
        # leg_jacobians_world(): per foot its own leg's three joint columns, as one fancy index into _jac.
        self._leg_jac_index = (np.arange(N_FEET)[:, None, None], np.arange(3)[None, :, None],
                               np.asarray(ids.joint_dof_adr).reshape(N_FEET, 1, 3))
        self._jac_dot = np.zeros((N_FEET, 3, nv))      # and time derivatives (stance feet only)
        self._jac_dot_blocks = tuple(self._jac_dot)
        self._jac_dot_rows = self._jac_dot.reshape(3 * N_FEET, nv)
        self._mass_matrix = np.zeros((nv, nv))
        self._mass_base_rows = self._mass_matrix[self._root_dofs]
        self._mass_joint_rows = (self._mass_matrix[ids.joint_dof_index] if isinstance(ids.joint_dof_index, slice)
                                 else None)
        self._contact_wrench = np.zeros(6)
        # foot_jacobian_tables(): per foot its leg's joint dofs on the foot body's chain of dofs (-1: off it, a
        # zero Jacobian column), walked as mj_jac walks it (from the nearest body with dofs up dof_parentid).
        leg_dofs = np.full((N_FEET, 3), -1, dtype=np.int64)
        for k, body in enumerate(self._foot_body):
            chain = set(_dof_chain(m, body))
            for j in range(3):
                dof = int(ids.joint_dof_adr[3 * k + j])
                if dof in chain:
                    leg_dofs[k, j] = dof
        self._foot_tables = FootJacobianTables(
            cdof=d.cdof, subtree_com=d.subtree_com, geom_xpos=d.geom_xpos,
            foot_geom=np.asarray(ids.foot_geom, dtype=np.int64),
            foot_root=np.asarray(m.body_rootid[np.asarray(ids.foot_body)], dtype=np.int64),
            foot_radius_m=float(ids.foot_radius_m), leg_dofs=leg_dofs)
        self._qfrc_feet = np.zeros(nv)                 # foot_forces_joint_torques()'s generalised force
        self._trunk_qvel_view = d.qvel[ids.root_dof_adr:ids.root_dof_adr + 6]     # trunk_motion_views()
        self._trunk_pos_view = d.xpos[trunk]
        for view in (self._trunk_qvel_view, self._trunk_pos_view):
            view.flags.writeable = False
        self._zero3 = np.zeros(3)
        # Every robot-terrain contact has 3 or more dimensions (normal and two tangents in efc_force):
        # no explicit contact pairs, and condim >= 3 on both sides.
        # Geoms that cannot collide (drawn only: contype and conaffinity 0) do not count.
        colliding = (ids.robot_geom | ids.terrain_geom) & ((m.geom_contype != 0) | (m.geom_conaffinity != 0))
        self._contacts_3d = m.npair == 0 and bool(np.all(m.geom_condim[colliding] >= 3))
        # The model's options, read (the cone) every tick: each model.opt builds a new wrapper (~1 us), this one
        # reads the model's memory as well, so it sees an option edited in place.
        self._opt = m.opt
        # Inverse dynamics: the rows of its linear system are the base's 6 equations of motion and
        # 3 per leg (stance: the foot's acceleration is zero; swing: the leg's joint accelerations).
        # Square when nv = 6 + 12 (always for this robot), then solved by LAPACK's dgesv (kept in
        # Fortran order, LAPACK's: no transposition on the way in); numpy's solve costs twice the call.
        n_rows = 6 + 3 * N_FEET
        self._id_square = n_rows == nv
        self._id_matrix = np.zeros((n_rows, nv), order="F")
        self._id_rhs = np.zeros(n_rows)
        self._id_matrix_base, self._id_matrix_legs = self._id_matrix[:6], self._id_matrix[6:]
        self._id_rhs_base, self._id_rhs_legs = self._id_rhs[:6], self._id_rhs[6:]
        self._id_select = np.zeros((N_FEET, 3, nv))
        for k in range(N_FEET):
            self._id_select[k, np.arange(3), ids.joint_dof_adr[3 * k:3 * k + 3]] = 1.0
        # inverse_dynamics_inputs()' answer: MuJoCo's arrays the system is formed from, and one int table of how to
        # read them (the compiled call's arguments cost ~0.17 us each), its rows:
        #   0: nv, N_FEET, the feet rows' width, the number of mass-matrix entries, the base's first dof;
        #   per foot: its geom, its body, the body's root body, then the dofs moving it, MuJoCo's chain from the
        #     body's last dof to the root (the order mj_jac walks them), padded with -1;
        #   per dof: whether mj_jacDot forms its cdof_dot from its body's velocity (a ball joint or a free joint's
        #     rotation), and its body;
        #   per entry of MuJoCo's sparse mass matrix (data.M, CSR, lower triangle): its row and column;
        #   the robot file's joints' dofs (12,).
        chains = [_dof_chain(m, body) for body in self._foot_body]
        width = 3 + max(map(len, chains))
        feet = np.full((N_FEET, width), -1, dtype=np.int64)
        for k, (geom, body, chain) in enumerate(zip(ids.foot_geom, self._foot_body, chains)):
            feet[k, :3 + len(chain)] = [geom, body, m.body_rootid[body], *chain]
        joint_type = m.jnt_type[m.dof_jntid]
        quat = (joint_type == mujoco.mjtJoint.mjJNT_BALL) | (
            (joint_type == mujoco.mjtJoint.mjJNT_FREE) & (np.arange(nv) >= m.jnt_dofadr[m.dof_jntid] + 3))
        rows = np.repeat(np.arange(nv), m.M_rownnz)
        cols = m.M_colind[np.concatenate([np.arange(a, a + n) for a, n in zip(m.M_rowadr, m.M_rownnz)])]
        layout = np.concatenate([[nv, N_FEET, width, len(rows), ids.root_dof_adr], feet.ravel(),
                                 np.stack([quat, m.dof_bodyid], axis=1).ravel(), np.stack([rows, cols], axis=1).ravel(),
                                 np.arange(nv)[ids.joint_dof_index]]).astype(np.int64)
        layout.flags.writeable = False
        # The system by its legs (_inverse_dynamics_by_legs): each foot's dof chain is the base's 6 dofs and its own
        # leg's 3 joints (a floating base with a leg per foot: every robot jumpcli knows), 6 + 12 dofs.
        self._joint_dof_list = [int(v) for v in np.arange(nv)[ids.joint_dof_index]]
        base = set(range(ids.root_dof_adr, ids.root_dof_adr + 6))
        self._id_by_legs = nv == 6 + N_JOINTS and all(
            set(chain) <= base | set(self._joint_dof_list[3 * k:3 * k + 3]) for k, chain in enumerate(chains))
        self._id_inputs = (d.M, d.cdof, d.cdof_dot, d.cvel, d.subtree_com, d.geom_xpos, self._qvel, self._qfrc_passive,
                           self._qfrc_bias, layout, float(ids.foot_radius_m), np.zeros((2, N_FEET, 3, nv)))
        # qpos, qvel of the last forward pass this class made (see step()), and whether that pass went through the
        # acceleration stage (the constraint forces; step() ends with the position and velocity stages alone).
        self._forwarded: tuple[bytes, bytes] | None = None
        self._accelerated = False
        # The contact forces of the last step()'s first physics step, when asked for (step_contact_snapshot).
        self._step_snapshot: ContactForceSnapshot = None
        # The robot-terrain contacts (_active_terrain_contacts) and the (time, ncon, nefc, qpos) they were found
        # at: several methods read them each tick, and they depend on the configuration alone.
        self._contacts_at: tuple[float, int, int, bytes] | None = None
        self._contacts: list[tuple[int, int, float, int, int, int]] = []
        # The last state() made and the (time, ncon, nefc, qpos, qvel) it was made at: asked again at the same
        # state (the settle's stillness test, after the tracking loop's read of the tick), it is the same one.
        self._state_at: tuple[float, int, int, bytes, bytes] | None = None
        self._state_made: MeasuredState | None = None
        # Per geom pair (geom1, geom2) of a contact, what _active_terrain_contacts makes of it: None (not the
        # robot on the terrain), else (role, sign, robot geom, terrain geom, the foot's bit in _contact_flags or 0).
        role = ids.contact_role
        self._terrain_pairs: list[list[tuple[int, float, int, int, int] | None]] = [[None] * m.ngeom
                                                                                   for _ in range(m.ngeom)]
        for g1, r1 in enumerate(role):
            for g2, r2 in enumerate(role):
                if r1 == CONTACT_TERRAIN and r2 >= CONTACT_ROBOT:
                    self._terrain_pairs[g1][g2] = (r2, 1.0, g2, g1, 1 << r2 if r2 >= 0 else 0)
                elif r2 == CONTACT_TERRAIN and r1 >= CONTACT_ROBOT:
                    self._terrain_pairs[g1][g2] = (r1, -1.0, g1, g2, 1 << r1 if r1 >= 0 else 0)
        # And what MeasuredState says of them: (bit k set: foot k touches, another robot geom touches).
        self._contact_flags: tuple[int, bool] = (0, False)
        self._contact_list = self.data.contact     # MuJoCo's contacts when _contacts was found

    def _forward(self) -> None:
        """``mj_forward``, remembering the (qpos, qvel) it was made at for :meth:`step`."""
        mujoco.mj_forward(self.model, self.data)
        self._forwarded = (self._qpos.tobytes(), self._qvel.tobytes())
        self._accelerated = True
        if self._gathered:
            self._refresh()

    def complete_forward(self) -> None:
        """Make MuJoCo's data what ``mj_forward`` leaves, for a reader of ``data``'s acceleration-stage arrays
        (``qacc``, ``efc_force``): after :meth:`step` they are made only when a contact force is asked for."""
        self._accelerate()

    def _accelerate(self) -> None:
        """The acceleration stage of the forward pass (actuation, smooth acceleration, constraint forces) when
        :meth:`step`'s ``mj_step1`` left it out: what ``mj_forward`` would have added, the same numbers (it reads
        the state, the controls and the warm start, and writes none of them)."""
        if not self._accelerated:
            m, d = self.model, self.data
            mujoco.mj_fwdActuation(m, d)
            mujoco.mj_fwdAcceleration(m, d)
            mujoco.mj_fwdConstraint(m, d)
            self._accelerated = True

    def _refresh(self) -> None:
        """Gather the joint rows the per-tick methods read when they are no views of MuJoCo's arrays (a robot
        file whose legs run in another order than the MJCF's); the foot centres are gathered by their readers."""
        for buffer, source, index in self._gathered:
            source.take(index, out=buffer)

    # ---------------------------------------------------------------- reset and step

    def reset_to_stand(self, com_height_m: float | None = None, joint_pos: np.ndarray | None = None,
                       base_xy: tuple[float, float] = (0.0, 0.0)) -> MeasuredState:
        """Put the robot at rest, trunk level, at ``base_xy`` and return its state.

        Args:
            com_height_m: world z of the whole-robot COM, m. None: as low as the terrain
                allows, i.e. the feet rest on the terrain under them (the highest-standing
                foot touches, none penetrates; feet over gaps are ignored).
            joint_pos: (12,) joint angles, rad; None: the stand keyframe.
            base_xy: trunk origin's world x, y, m.

        Raises:
            SimulationError: ``com_height_m`` is None and no foot has ground beneath it.
        """
        m, d, ids = self.model, self.data, self._ids
        mujoco.mj_resetDataKeyframe(m, d, ids.stand_key)
        if joint_pos is not None:
            d.qpos[ids.joint_qpos_adr] = np.asarray(joint_pos, dtype=float).reshape(N_JOINTS)
        root = ids.root_qpos_adr
        d.qpos[root:root + 2] = base_xy
        d.qpos[root + 3:root + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        if com_height_m is None:
            contacts = contact_points_world(d, ids)
            ground = np.array([self.terrain.height_m(x, y) for x, y, _ in contacts])
            supported = np.isfinite(ground)
            if not supported.any():
                raise SimulationError(f"reset_to_stand: no ground under any foot at base_xy "
                                      f"{tuple(base_xy)}; give com_height_m")
            lift_m = float(np.max(ground[supported] - contacts[supported, 2]))
        else:
            lift_m = float(com_height_m) - float(d.subtree_com[ids.trunk_body, 2])
        d.qpos[root + 2] += lift_m
        self._forward()
        return self.state()

    def place(self, com_pos_world_m: np.ndarray, R_world_body: np.ndarray, feet_world_m: np.ndarray,
              iterations: int = 8) -> tuple[MeasuredState, np.ndarray]:
        """Put the robot at rest with its whole-body COM, trunk rotation and foot contact points given.

        The legs are solved by :meth:`leg_inverse_kinematics`; as the legs carry mass, the
        trunk position is corrected until the COM is where asked (a few iterations).
        Velocities and warm starts are zeroed (``mj_resetData``). Returns the state and the
        joint angles (12,).

        Raises:
            SimulationError: a foot cannot be reached (out of reach or beyond a joint limit).
        """
        m, d, ids = self.model, self.data, self._ids
        com_des = np.asarray(com_pos_world_m, dtype=float).reshape(3)
        R = np.asarray(R_world_body, dtype=float).reshape(3, 3)
        feet = np.asarray(feet_world_m, dtype=float).reshape(N_FEET, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R.reshape(9))
        mujoco.mj_resetData(m, d)
        root = ids.root_qpos_adr
        d.qpos[root + 3:root + 7] = quat
        trunk_pos = com_des.copy()
        q = self.stand_joint_pos_rad
        for _ in range(iterations):
            d.qpos[root:root + 3] = trunk_pos
            q, exact = self.leg_inverse_kinematics(feet, trunk_pos, R)
            if not exact.all():
                bad = ", ".join(self.robot.leg_names[k] for k in np.flatnonzero(~exact))
                raise SimulationError(f"place: foot {bad} cannot reach its position "
                                      f"(COM {np.round(com_des, 3).tolist()})")
            d.qpos[ids.joint_qpos_adr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            trunk_pos = trunk_pos + (com_des - d.subtree_com[ids.trunk_body])
        d.qpos[root:root + 3] = trunk_pos
        q, _ = self.leg_inverse_kinematics(feet, trunk_pos, R)
        d.qpos[ids.joint_qpos_adr] = q
        self._forward()
        return self.state(), q

    @property
    def trunk_body_id(self) -> int:
        """MuJoCo id of the trunk body (``data.xpos[id]`` is the trunk origin)."""
        return self._ids.trunk_body

    @property
    def stand_joint_pos_rad(self) -> np.ndarray:
        """(12,) joint angles of the MJCF's stand keyframe, rad."""
        return self.model.key_qpos[self._ids.stand_key, self._ids.joint_qpos_adr].copy()

    def leg_inverse_kinematics(self, feet_world_m: np.ndarray, trunk_pos_world_m: np.ndarray | None = None,
                               R_world_body: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (12,) putting the foot contact points at ``feet_world_m`` (4, 3), world, m.

        For the trunk pose given (default: the current one). The contact point is the sphere's
        bottom (world z), so the sphere centre goes ``foot_radius_m`` above it. Closed form
        (see :class:`LegGeometry`); also returns (4,) bool, True where the foot is reached
        exactly (else the nearest reachable angles within the joint ranges).
        """
        d, ids = self.data, self._ids
        pos = d.xpos[ids.trunk_body] if trunk_pos_world_m is None else np.asarray(trunk_pos_world_m, float)
        R = d.xmat[ids.trunk_body].reshape(3, 3) if R_world_body is None else np.asarray(R_world_body, float)
        centres = np.asarray(feet_world_m, dtype=float).reshape(N_FEET, 3) + np.array([0.0, 0.0, ids.foot_radius_m])
        return self._legs.inverse((centres - pos) @ R)

    @property
    def leg_geometry(self) -> LegGeometry:
        """The legs' closed-form kinematics of the simulated model (:class:`jumpcli.robots.kinematics.LegGeometry`)."""
        return self._legs

    def leg_inverse_kinematics_body(self, centres_trunk_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (12,) putting the foot sphere centres at ``centres_trunk_m`` (4, 3), trunk frame."""
        return self._legs.inverse(centres_trunk_m)

    def leg_retracted(self, joint_pos_rad: np.ndarray, length_m: float) -> np.ndarray:
        """(12,) joint angles with every leg pulled in along its hip-to-foot line to at most ``length_m``."""
        return self._legs.retract(joint_pos_rad, length_m)

    def leg_forward_kinematics_body(self, joint_pos_rad: np.ndarray) -> np.ndarray:
        """(4, 3) foot sphere centres in the trunk frame for joint angles (12,), closed form."""
        return self._legs.forward(joint_pos_rad)

    def leg_knees_body(self, joint_pos_rad: np.ndarray) -> np.ndarray:
        """(4, 3) knee axis centres in the trunk frame for joint angles (12,), closed form."""
        return self._legs.knees(joint_pos_rad)

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, time_s: float = 0.0) -> MeasuredState:
        """Reset MuJoCo's data (warm starts included) and set the generalised state; for replay."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = np.asarray(qpos, dtype=float).reshape(m.nq)
        d.qvel[:] = np.asarray(qvel, dtype=float).reshape(m.nv)
        d.time = float(time_s)
        self._forward()
        return self.state()

    @property
    def qpos(self) -> np.ndarray:
        """(nq,) copy of the generalised positions (free joint: position, quaternion w x y z; then joints)."""
        return self.data.qpos.copy()

    def copy_generalised_state(self, qpos_out: np.ndarray, qvel_out: np.ndarray) -> None:
        """Write :attr:`qpos` (nq,) and :attr:`qvel` (nv,) into ``qpos_out`` and ``qvel_out`` (e.g. a record's
        rows) without the copies in between."""
        qpos_out[...] = self._qpos
        qvel_out[...] = self._qvel

    @property
    def qvel(self) -> np.ndarray:
        """(nv,) copy of the generalised velocities (free joint: linear world, angular body; then joints)."""
        return self.data.qvel.copy()

    def set_trunk_force(self, force_world_n: np.ndarray) -> None:
        """Apply an external force, world frame, N, at the trunk's centre of mass until changed.

        A disturbance (a push), never part of a controller: held through every physics step
        of the following :meth:`step` calls. Pass zeros to remove it.
        """
        f = np.asarray(force_world_n, dtype=float).reshape(3)
        if not all_finite(f):
            raise SimulationError(f"non-finite trunk force {f}")
        self._trunk_force[...] = f
        self._trunk_torque[...] = 0.0

    def clamp_torques(self, torques_nm: np.ndarray) -> tuple[np.ndarray, int]:
        """Clip (12,) joint torques, N m, to the motor limits; also return how many were clipped."""
        tau = np.asarray(torques_nm, dtype=float).reshape(N_JOINTS)
        if not all_finite(tau):
            raise SimulationError(f"non-finite joint torque command at t = {self.data.time:.4f} s: {tau}")
        clipped = np.minimum(np.maximum(tau, self._neg_torque_limit), self.torque_limit_nm)  # np.clip's formula
        return clipped, int(np.count_nonzero(clipped != tau))

    def step(self, torques_nm: np.ndarray, n_substeps: int | None = None, *, clamped: bool = False,
             contact_snapshot: bool = False) -> int:
        """Hold (12,) joint torques, N m, for ``n_substeps`` physics steps (default: one control period).

        Torques beyond the motor limits are clipped. Returns the number of clipped joints.
        ``clamped``: the torques are :meth:`clamp_torques`'s answer already (a loop that records
        them clipped): applied as they are, and 0 returned.
        Afterwards the data is forwarded at the new state, so kinematics, contacts and contact
        forces describe it (``mj_step`` alone leaves them one physics step behind): by
        ``mj_step1`` (the position and velocity stages), the acceleration stage (the contact
        forces) made only when :meth:`contact_forces_world` or :meth:`contact_force_snapshot` asks,
        with the torques of this step: the next step's ``mj_step2`` makes it anew with its own
        torques, so a tick that reads no contact force skips one constraint solve (~40 % of an
        ``mj_forward``). ``mj_step1`` then ``mj_step2`` is MuJoCo's own split of ``mj_step``.

        The first physics step reuses that forward pass when qpos and qvel are still the
        ones it was made at: ``mj_step2`` (actuation, constraint solve with the new torques
        and pushes, integration) instead of ``mj_step``, bit-identical to it. Edit the model
        between steps only with a ``mujoco.mj_forward`` after the edit.

        ``contact_snapshot``: keep the contact forces of this step's first physics step, the ones the
        torques given make at the state the step starts from (:meth:`step_contact_snapshot`).

        Raises:
            SimulationError: the torques are not finite or the simulation diverged.
        """
        m, d = self.model, self.data
        clipped, n_saturated = (torques_nm, 0) if clamped else self.clamp_torques(torques_nm)
        if self._ctrl_joints is not None:
            self._ctrl_joints[...] = clipped
        else:
            d.ctrl[self._ids.actuator_index] = clipped
        n = self.n_substeps if n_substeps is None else n_substeps
        self._step_snapshot = None
        if n > 0 and self._forwarded == (self._qpos.tobytes(), self._qvel.tobytes()):
            # The state's contacts (the pass was made at it; asked before the step moves the time and qpos).
            contacts = self._active_terrain_contacts() if contact_snapshot else None
            mujoco.mj_step2(m, d)
            n -= 1
            if contacts:
                self._step_snapshot = self._snapshot_of(contacts)
        elif n > 0 and contact_snapshot:
            mujoco.mj_step(m, d)
            n -= 1
            # mj_step's collision was made at the state the step started from: its contacts, read afresh (and
            # forgotten: the cache's key is the state after the step).
            self._contacts_at = None
            contacts = self._active_terrain_contacts()
            self._step_snapshot = self._snapshot_of(contacts) if contacts else None
            self._contacts_at = None
        for _ in range(n):
            mujoco.mj_step(m, d)
        mujoco.mj_step1(m, d)
        self._forwarded = (self._qpos.tobytes(), self._qvel.tobytes())
        self._accelerated = False
        if self._gathered:
            self._refresh()
        self._check_divergence()
        return n_saturated

    def step_contact_snapshot(self) -> ContactForceSnapshot:
        """The last :meth:`step`'s ``contact_snapshot``: :meth:`contact_force_snapshot` of its first physics step (the
        contacts of the state it started from, the forces its torques made there); None without a foot contact or
        when not asked for."""
        return self._step_snapshot

    def _check_divergence(self) -> None:
        d = self.data
        if any(self._warning_counts.tolist()):             # any warning at all: look at the ones that matter
            warned = [w.name for w in _DIVERGENCE_WARNINGS if d.warning[w].number > 0]
            if warned:
                raise SimulationError(f"simulation diverged at t = {d.time:.4f} s "
                                      f"(MuJoCo warnings: {', '.join(warned)})")
        qpos, qvel, qacc = self._qpos, self._qvel, self._qacc
        # Finite when every entry is (squares overflowing, |x| > 1e154, go to the entrywise check).
        # (ndarray.dot: BLAS's dot product, without the matmul operator's general machinery.)
        if not math.isfinite(qpos.dot(qpos) + qvel.dot(qvel) + qacc.dot(qacc)) and not (
                np.isfinite(qpos).all() and np.isfinite(qvel).all() and np.isfinite(qacc).all()):
            raise SimulationError(f"simulation diverged at t = {d.time:.4f} s (NaN state)")

    # ---------------------------------------------------------------- measurements

    def state(self) -> MeasuredState:
        """The measured state now (see :class:`MeasuredState` for frames and units).

        Asked again at the same time, configuration and velocities (and contact count), the one made then: it is a
        function of them (frozen, shared safely), and a tick that ends the settle phase read it twice (~10 us of the
        takeoff's first tick). As :meth:`step` says: edit the model only with a ``mujoco.mj_forward`` after the
        edit, and at another state than the last one read (or step first)."""
        d = self.data
        at = (d.time, d.ncon, d.nefc, self._qpos.tobytes(), self._qvel.tobytes())
        if at == self._state_at:
            return self._state_made
        mujoco.mj_subtreeVel(self.model, self.data)
        if self._gathered:
            self._refresh()
        self._active_terrain_contacts()
        feet_in_contact, trunk_contact = self._contact_flags
        # The per-tick path of MeasuredState: arrays copied for it alone and frozen in place (its __post_init__
        # would copy each once more); the contact flags one of the shared frozen masks.
        com, com_vel = self._com.copy(), self._com_vel.copy()
        R, omega = self._R_trunk.copy(), self._omega.copy()      # a free joint's angular velocity: body frame
        joint_pos, joint_vel = self._joint_pos.copy(), self._joint_vel.copy()
        # ndarray.take: np.take's own operation without its Python-level dispatch.
        feet = self._geom_xpos.take(self._foot_geom, axis=0)
        feet -= self._foot_offset                                 # the sphere centres' bottoms
        for arr in (com, com_vel, R, omega, feet, joint_pos, joint_vel):
            arr.setflags(write=False)
        ms = object.__new__(MeasuredState)
        ms.__dict__.update(time_s=self.data.time, com_pos_world_m=com, com_vel_world_mps=com_vel, R_world_body=R,
                           omega_body_radps=omega, foot_pos_world_m=feet, joint_pos_rad=joint_pos,
                           joint_vel_radps=joint_vel, foot_contact=FOOT_MASKS[feet_in_contact],
                           trunk_contact=trunk_contact)
        self._state_at, self._state_made = at, ms
        return ms

    def _active_terrain_contacts(self) -> list[tuple[int, int, float, int, int, int]]:
        """(contact index, role, sign, efc address, robot geom, terrain geom) for each robot-terrain contact
        in the solver, in MuJoCo's contact order.

        ``role`` is the foot's leg index, or CONTACT_ROBOT for any other robot geom.
        ``sign`` is +1 when the robot geom is the contact's geom2: MuJoCo's contact force,
        rotated to the world frame, is the force geom1 applies on geom2. One pass over
        plain lists (a handful of contacts: cheaper than numpy's per-call cost), each contact's geom pair
        looked up in a table made at construction, made once per
        tick: which contacts the solver holds depends on qpos alone (the scene has no mocap bodies; the
        number of contacts and constraint rows are in the key as well, against a model edited in place),
        and the state, the contact forces, the bodies touching and the strikes all read them every tick.
        The list is shared: do not modify it.
        """
        d = self.data
        at = (d.time, d.ncon, d.nefc, self._qpos.tobytes())
        if at == self._contacts_at:
            return self._contacts
        found = []
        feet = 0                    # bit k: foot k touches
        trunk = False               # another robot geom touches
        # MuJoCo's contact list as of now (a view of the data, its length this tick's ncon), kept with the
        # contacts for the methods that read their frames this tick (each d.contact builds a new one).
        con = self._contact_list = d.contact
        if d.ncon > 0:
            pairs = self._terrain_pairs
            for i, ((g1, g2), adr) in enumerate(zip(con.geom.tolist(), con.efc_address.tolist())):
                pair = pairs[g1][g2]
                if adr < 0 or pair is None:
                    continue
                role, sign, robot_geom, terrain_geom, foot_bit = pair
                found.append((i, role, sign, adr, robot_geom, terrain_geom))
                if foot_bit:
                    feet |= foot_bit
                else:
                    trunk = True
        self._contacts_at, self._contacts = at, found
        self._contact_flags = (feet, trunk)
        return found

    def contact_forces_world(self) -> np.ndarray:
        """(4, 3) force the terrain applies on each foot, world frame, N (zero when airborne).

        The sum over each foot's terrain contacts of MuJoCo's contact force (``mj_contactForce``:
        with the elliptic cone, the contact's constraint forces ``efc_force`` in its frame,
        normal then the two tangents), rotated to the world frame.
        """
        contacts = self._active_terrain_contacts()
        if not any(c[1] >= 0 for c in contacts):
            return np.zeros((N_FEET, 3))
        self._accelerate()
        return self._forces_of(contacts)

    def _forces_of(self, contacts: list[tuple[int, int, float, int, int, int]]) -> np.ndarray:
        """:meth:`contact_forces_world` of ``contacts`` (:meth:`_active_terrain_contacts`' list) from the data's
        constraint forces as they are."""
        if not (self._contacts_3d and self._opt.cone == ELLIPTIC_CONE):
            d = self.data
            con = d.contact
            forces = np.zeros((N_FEET, 3))
            wrench = self._contact_wrench
            for i, k, sign, _, _, _ in contacts:
                if k >= 0:
                    mujoco.mj_contactForce(self.model, d, i, wrench)
                    forces[k] += sign * con.frame[i].reshape(3, 3).T @ wrench[:3]
            return forces
        # Elliptic cone: mj_contactForce is efc_force[adr:adr + 3]; the rollout's recording reads the same
        # arithmetic for many ticks at once (contact_forces_from_snapshots), this tick's alone here.
        return contact_forces_from_snapshots([self._snapshot_of(contacts)])[0]

    def contact_force_snapshot(self) -> ContactForceSnapshot:
        """What :meth:`contact_forces_world` reads now, kept to be turned into forces later, many ticks at
        once (:func:`contact_forces_from_snapshots`, the same numbers bit for bit): the tick's robot-terrain
        contacts (the shared list, not copied) and copies of MuJoCo's contact frames and constraint forces;
        None without a foot contact; without the elliptic cone and 3-d contacts, the forces themselves."""
        contacts = self._active_terrain_contacts()
        if not (self._contacts_3d and self._opt.cone == ELLIPTIC_CONE):
            return self.contact_forces_world()
        if not contacts:
            return None
        self._accelerate()
        return self._snapshot_of(contacts)

    def _snapshot_of(self, contacts: list[tuple[int, int, float, int, int, int]]) -> ContactForceSnapshot:
        """:meth:`contact_force_snapshot`'s answer for ``contacts`` (:meth:`_active_terrain_contacts`' list, not
        empty) from the data's contact frames and constraint forces as they are."""
        if not (self._contacts_3d and self._opt.cone == ELLIPTIC_CONE):
            return self._forces_of(contacts)
        return contacts, self._contact_list.frame.copy(), self.data.efc_force.copy()

    def _foot_jacobians_full(self) -> tuple[np.ndarray, np.ndarray]:
        """(4, 3, nv) translational Jacobians of the foot contact points, world frame, and the points (4, 3).

        Both are this object's scratch buffers, overwritten by the next call: copy to keep.
        """
        m, d = self.model, self.data
        self._geom_xpos.take(self._foot_geom, axis=0, out=self._foot_centres)
        np.subtract(self._foot_centres, self._foot_offset, out=self._points)
        for jac, point, body in zip(self._jac_blocks, self._point_rows, self._foot_body):
            mujoco.mj_jac(m, d, jac, None, point, body)
        return self._jac, self._points

    def foot_jacobians_world(self) -> np.ndarray:
        """(4, 3, 12) translational Jacobians of the feet, world frame, m/rad; trunk held still.

        Row block k maps joint velocities to the velocity of the point of foot k's shank that
        is at its contact point now (where the ground force acts; a rolling sphere's contact
        point itself moves like the sphere centre). Column j is the robot file's joint j; the floating
        base's columns are dropped. A torque
        ``tau = -J[k].T @ f`` makes leg k push the ground with ``-f``, i.e. the ground push
        the robot with ``f`` (plus the legs' own gravity and inertia, see
        :meth:`inverse_dynamics_torques`).
        """
        jac, _ = self._foot_jacobians_full()
        return jac[:, :, self._ids.joint_dof_index].copy()

    def leg_jacobians_world(self) -> np.ndarray:
        """(4, 3, 3) block k: :meth:`foot_jacobians_world`'s for foot k with respect to its own leg's joints
        (the robot file's joints ``3 k .. 3 k + 2``), world frame, m/rad."""
        self._foot_jacobians_full()
        return self._jac[self._leg_jac_index]

    def foot_jacobian_tables(self) -> FootJacobianTables:
        """What :meth:`foot_forces_joint_torques`' arithmetic reads, for a compiled copy of it
        (:func:`jumpcli.control.kernels.foot_forces_joint_torques`): views of MuJoCo's data, current after
        every :meth:`step` (MjData's arrays never move), and the model's index tables."""
        return self._foot_tables

    def trunk_motion_views(self) -> tuple[np.ndarray, np.ndarray]:
        """(6,) the free joint's velocities (the trunk's world linear velocity, m/s, then its body-frame angular
        velocity, rad/s: :attr:`qvel`'s first six) and (3,) the trunk origin's world position, m (``data.xpos``):
        read-only views of MuJoCo's data, current after every :meth:`step`, for a compiled caller that forms the
        feet's velocities itself."""
        return self._trunk_qvel_view, self._trunk_pos_view

    def foot_forces_joint_torques(self, foot_forces_world_n: np.ndarray) -> np.ndarray:
        """(12,) ``sum_k J_k^T f_k`` on the joints, N m: the generalised force of the forces (4, 3), world, N,
        acting on the feet at their contact points (:meth:`foot_jacobians_world`'s J; the floating base's
        entries dropped). ``tau = -J^T f`` makes the legs push the ground with ``-f``.

        MuJoCo's ``mj_applyFT`` per foot (the point's Jacobian and its transpose times the force, in C):
        the same numbers as ``einsum("kij,ki->kj", leg_jacobians_world(), f)``, a foot's Jacobian having
        no other leg's joints, without the Jacobians' trip through numpy.
        """
        m, d = self.model, self.data
        self._geom_xpos.take(self._foot_geom, axis=0, out=self._foot_centres)
        np.subtract(self._foot_centres, self._foot_offset, out=self._points)
        forces = np.asarray(foot_forces_world_n, dtype=float).reshape(N_FEET, 3)
        qfrc = self._qfrc_feet
        qfrc[:] = 0.0
        zero = self._zero3
        for force, point, body in zip(forces, self._point_rows, self._foot_body):
            mujoco.mj_applyFT(m, d, force, zero, point, body, qfrc)
        return qfrc[self._ids.joint_dof_index].copy()

    # ---------------------------------------------------------------- control helpers

    def joint_pd(self, q_des_rad: np.ndarray, kp: float | np.ndarray, kd: float | np.ndarray,
                 qd_des_radps: np.ndarray | None = None) -> np.ndarray:
        """(12,) joint torques, N m: ``kp (q_des - q) + kd (qd_des - qd)``; gains per joint or scalar.

        Units: kp in N m/rad, kd in N m s/rad; ``qd_des`` defaults to zero. Not clamped.
        """
        tau = np.asarray(kp) * (np.asarray(q_des_rad, dtype=float) - self._joint_pos)
        if qd_des_radps is None:
            tau -= np.asarray(kd) * self._joint_vel
        else:
            tau += np.asarray(kd) * (np.asarray(qd_des_radps, dtype=float) - self._joint_vel)
        return tau

    def gravity_coriolis_torques(self) -> np.ndarray:
        """(12,) joint part of MuJoCo's bias force (gravity + Coriolis/centrifugal), N m.

        At rest it is the torque each joint needs to hold its own leg's weight when the
        trunk is held; add ``-J.T f`` for the ground forces.
        """
        return self._joint_bias.copy()

    def joint_bias_view(self) -> np.ndarray:
        """(12,) :meth:`gravity_coriolis_torques` as a read-only view, current after every :meth:`step` (MuJoCo's
        ``qfrc_bias`` rows of the joints, or the buffer gathered from them): for a compiled caller."""
        view = self._joint_bias.view()
        view.flags.writeable = False
        return view

    def inverse_dynamics_torques(self, foot_forces_world_n: np.ndarray, contact_mask: np.ndarray,
                                 qdd_joints_des_radps2: np.ndarray | None = None) -> np.ndarray:
        """(12,) joint torques, N m, that make the ground push with the given forces, legs' dynamics included.

        Solves the whole-body equations at the current state, ``M qdd + h = S^T tau + passive
        + sum_k J_k^T f_k``, for the torques together with the base and joint accelerations,
        assuming stance feet (``contact_mask``) stay put (``J_k qdd + dJ_k qd = 0``) and swing
        joints accelerate as ``qdd_joints_des`` (default 0). Unlike ``-J^T f`` this pays for
        the legs' gravity and for accelerating the legs along with the body. Joint dry
        friction is not included; torques are not clamped.

        The accelerations solve a square system (the base's 6 unactuated rows of the equations
        of motion, 3 rows per leg: its stance constraint or its swing accelerations), by its legs
        (:meth:`_inverse_dynamics_by_legs`: each stance leg's 3 x 3 block, then the base's 6 x 6 system);
        where that has no answer (a singular block: a stance leg fully straight, which the knee's range
        prevents) or the robot is not a base with a leg per foot, the whole system by LU, or, singular, by
        least squares. Then ``tau = (M qdd + h - passive - sum_k J_k^T f_k)`` on the joints.

        Args:
            foot_forces_world_n: (4, 3) planned forces of the ground on each foot, world, N.
            contact_mask: (4,) bool, feet in stance; other feet get no force.
            qdd_joints_des_radps2: (12,) desired joint accelerations, rad/s^2, used for swing legs only.
        """
        m, d = self.model, self.data
        forces = np.asarray(foot_forces_world_n, dtype=float).reshape(N_FEET, 3)
        stance = np.asarray(contact_mask, dtype=bool).reshape(N_FEET).tolist()
        qdd_des = (None if qdd_joints_des_radps2 is None
                   else np.asarray(qdd_joints_des_radps2, dtype=float).reshape(N_JOINTS))
        mujoco.mj_fullM(m, d, self._mass_matrix)
        self._foot_jacobians_full()
        for k in range(N_FEET):
            if stance[k]:
                mujoco.mj_jacDot(m, d, self._jac_dot_blocks[k], None, self._point_rows[k], self._foot_body[k])
        if self._id_by_legs:
            tau = self._inverse_dynamics_by_legs(forces.tolist(), stance,
                                                 None if qdd_des is None else qdd_des.tolist())
            if tau is not None:
                return tau
        return self._inverse_dynamics_stacked(forces.reshape(3 * N_FEET), stance, qdd_des)

    def _inverse_dynamics_by_legs(self, forces: list, stance: list[bool],
                                  qdd_des: list[float] | None) -> np.ndarray | None:
        """:meth:`inverse_dynamics_torques`' system solved by its legs, from the mass matrix, the feet's Jacobians
        and (stance feet) their derivatives made: a stance leg's joint accelerations are ``qdd_k = g_k - G_k qdd_b``
        (its 3 x 3 block ``J_kk`` solved for ``-dJ_k qd`` and the base block ``J_kb``), a swing leg's its desired ones;
        put into the base's 6 rows, they leave a 6 x 6 system for the base's ``qdd_b``. Gaussian elimination with
        partial pivoting (:func:`_eliminate`) on Python floats, the same operations in the same order as the
        takeoff's compiled copy (:func:`jumpcli.control.kernels.inverse_dynamics_tau_by_legs`: bit for bit). None when a
        block is singular or the torques are not finite. Its 18 x 18 LU cost the takeoff's tick ~4 us more."""
        nv = len(self._qvel)
        M = self._mass_matrix.tolist()
        jac, jac_dot = self._jac.tolist(), self._jac_dot.tolist()
        qvel, passive, bias = self._qvel.tolist(), self._qfrc_passive.tolist(), self._qfrc_bias.tolist()
        b0 = self._ids.root_dof_adr
        dofs = self._joint_dof_list
        rhs_dyn = []                                   # M qdd - S^T tau, with sum_k J_k^T f_k
        for c in range(nv):
            s = passive[c] - bias[c]
            for k in range(N_FEET):
                if stance[k]:
                    for a in range(3):
                        s += forces[k][a] * jac[k][a][c]
            rhs_dyn.append(s)
        S = [[M[b0 + i][b0 + j] for j in range(6)] + [rhs_dyn[b0 + i]] for i in range(6)]
        X: list = [None] * N_FEET
        for k in range(N_FEET):
            dk = dofs[3 * k:3 * k + 3]
            if stance[k]:
                # [J_kk | -dJ_k qd | J_kb] solved for [g_k | G_k].
                Xk = []
                for a in range(3):
                    s = 0.0
                    for c in range(nv):
                        s += jac_dot[k][a][c] * qvel[c]
                    ja = jac[k][a]
                    Xk.append([ja[dk[0]], ja[dk[1]], ja[dk[2]], -s] + [ja[b0 + j] for j in range(6)])
                if not _eliminate(Xk, 3, 7):
                    return None
                X[k] = Xk
                for i in range(6):
                    Mi, Si = M[b0 + i], S[i]
                    for b in range(3):
                        m_ib = Mi[dk[b]]
                        Si[6] -= m_ib * Xk[b][3]
                        for j in range(6):
                            Si[j] -= m_ib * Xk[b][4 + j]
            elif qdd_des is not None:
                for i in range(6):
                    Mi, Si = M[b0 + i], S[i]
                    for b in range(3):
                        Si[6] -= Mi[dk[b]] * qdd_des[3 * k + b]
        if not _eliminate(S, 6, 1):
            return None
        qdd = [0.0] * nv
        for j in range(6):
            qdd[b0 + j] = S[j][6]
        for k in range(N_FEET):
            for b in range(3):
                if stance[k]:
                    s = X[k][b][3]
                    for j in range(6):
                        s -= X[k][b][4 + j] * S[j][6]
                    qdd[dofs[3 * k + b]] = s
                elif qdd_des is not None:
                    qdd[dofs[3 * k + b]] = qdd_des[3 * k + b]
        tau = []
        for r in range(N_JOINTS):
            Md = M[dofs[r]]
            s = 0.0
            for c in range(nv):
                s += Md[c] * qdd[c]
            tau.append(s - rhs_dyn[dofs[r]])
        out = np.array(tau)
        return out if all_finite(out) else None

    def _inverse_dynamics_stacked(self, forces: np.ndarray, stance: list[bool],
                                  qdd_des: np.ndarray | None) -> np.ndarray:
        """:meth:`inverse_dynamics_torques`' system stacked whole (the base's rows, then 3 per leg) and solved by
        LAPACK's LU (``dgesv``), or by least squares where that has no answer; the mass matrix, the feet's Jacobians
        and their derivatives (stance feet) made. ``forces`` (12,)."""
        if not all(stance):
            forces = forces.copy()
            for k in range(N_FEET):
                if not stance[k]:
                    forces[3 * k:3 * k + 3] = 0.0
        rhs_dyn = self._qfrc_passive - self._qfrc_bias
        rhs_dyn += forces @ self._jac_rows                       # = M qdd - S^T tau, with sum_k J_k^T f_k

        rows, rhs = self._id_matrix, self._id_rhs
        self._id_matrix_base[...] = self._mass_base_rows          # unactuated rows: no torque
        self._id_rhs_base[...] = rhs_dyn[self._root_dofs]
        self._id_matrix_legs[...] = self._jac_rows                # stance: J_k qdd = -dJ_k qd
        np.negative(self._jac_dot_rows @ self._qvel, out=self._id_rhs_legs)
        for k in range(N_FEET):
            if not stance[k]:                                     # swing: qdd_leg = qdd_des
                r = slice(6 + 3 * k, 9 + 3 * k)
                rows[r] = self._id_select[k]
                rhs[r] = 0.0 if qdd_des is None else qdd_des[3 * k:3 * k + 3]
        qdd = None
        if self._id_square:
            _, _, qdd, info = _dgesv(rows, rhs)
            if info != 0 or not all_finite(qdd):
                qdd = None
        if qdd is None:
            # Least squares so that a straight (singular) stance leg still yields an answer.
            qdd = np.linalg.lstsq(rows, rhs, rcond=None)[0]
        joint_rows = self._mass_joint_rows if self._mass_joint_rows is not None else self._mass_matrix[self._ids.joint_dof_index]
        return joint_rows @ qdd - rhs_dyn[self._ids.joint_dof_index]

    def inverse_dynamics_inputs(self) -> tuple[np.ndarray | float, ...]:
        """What :meth:`inverse_dynamics_torques` reads of MuJoCo's data, for a caller that forms and solves its system
        itself (the takeoff's compiled mapping, :func:`jumpcli.control.kernels.inverse_dynamics_tau_by_legs`, which
        documents the tuple): views of MuJoCo's sparse mass matrix ``M``, ``cdof``, ``cdof_dot``, ``cvel``,
        ``subtree_com``, ``geom_xpos``, ``qvel``, ``qfrc_passive``, ``qfrc_bias`` (all of the last forward pass: no
        MuJoCo call), one int table of how to read them (the feet's dof chains, the dofs, the mass matrix's entries,
        the joints' dofs), the feet's radius and scratch (2, 4, 3, nv) for the feet's Jacobians and their
        derivatives. Read-only but for the scratch (overwritten by each use)."""
        return self._id_inputs

    # ---------------------------------------------------------------- whole-body contact and momentum (tracking)

    def centroidal_angular_velocity_body(self, after_state: bool = False) -> np.ndarray:
        """(3,) the whole robot's average angular velocity in the trunk frame, rad/s: ``R^T I_c^-1 L_c``.

        ``L_c`` is the angular momentum of every body about the whole-robot COM and ``I_c``
        their composite inertia about it (world axes), ``R`` the trunk's rotation. This is
        the angular velocity of the single rigid body the planner models, the one the flight
        keeps (with ``L_c``); while the legs move relative to the trunk (feet planted, the
        trunk rolling over them) it differs from the trunk's own rate,
        :attr:`MeasuredState.omega_body_radps`.

        ``after_state``: the caller asks right after :meth:`state`, with the data untouched since, so that MuJoCo's
        subtree momenta are those ``state()``'s ``mj_subtreeVel`` just made (the tracking loop's tick: the call,
        ~2 us, made once a tick instead of twice; its outputs are a function of the data alone).
        """
        if not after_state:
            mujoco.mj_subtreeVel(self.model, self.data)
        # composite_inertia_world's sum, as one matrix-vector product over the tree's cinert rows (ndarray.dot:
        # the same dgemv as @, without the matmul ufunc's ~1 us of dispatch); then the 3 x 3 solve by cofactors
        # and R^T, in float arithmetic (numpy's solve alone costs more than all of it).
        xx, yy, zz, xy, xz, yz = self._ones_tree.dot(self._cinert_tree)[:6].tolist()
        lx, ly, lz = self._angmom.tolist()
        c00, c01, c02 = yy * zz - yz * yz, xz * yz - xy * zz, xy * yz - xz * yy
        c11, c12, c22 = xx * zz - xz * xz, xy * xz - xx * yz, xx * yy - xy * xy
        det = xx * c00 + xy * c01 + xz * c02
        wx = (c00 * lx + c01 * ly + c02 * lz) / det
        wy = (c01 * lx + c11 * ly + c12 * lz) / det
        wz = (c02 * lx + c12 * ly + c22 * lz) / det
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._R_trunk.tolist()
        return np.array([r00 * wx + r10 * wy + r20 * wz, r01 * wx + r11 * wy + r21 * wz,
                         r02 * wx + r12 * wy + r22 * wz])

    def centroidal_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What :meth:`centroidal_angular_velocity_body` reads of MuJoCo's data, for a caller that forms it itself
        (the tracking loop's compiled tick, :func:`jumpcli.control.kernels.centroidal_omega_attitude`): views of
        ones over the robot's bodies (nb,), their ``cinert`` rows (nb, 10), the trunk's subtree angular momentum
        (3,) and its rotation (3, 3), current right after :meth:`state` (its ``mj_subtreeVel``). Read-only."""
        return self._centroidal_inputs

    def terrain_contact_bodies(self) -> tuple[str, ...]:
        """Names of the robot bodies touching the terrain now through a geom other than a foot (sorted, unique).

        ``MeasuredState.trunk_contact`` says whether there is any; this says which (``"trunk"``,
        ``"FR_shank"``, ``"HL_thigh"``, ...). A contact counts once the solver holds it.
        """
        body_name = self._geom_body_name
        return tuple(sorted({body_name[g] for _, role, _, _, g, _ in self._active_terrain_contacts()
                             if role == CONTACT_ROBOT}))

    def obstacle_strikes(self) -> tuple[ObstacleStrike, ...]:
        """The robot's contacts with obstacles now (see :class:`ObstacleStrike`), in MuJoCo's contact order.

        Standing on the ground, on a box's top or on the ground beside a gap is no strike. A
        contact strikes when it is with a hurdle (any contact), with a platform's side or rim
        or the side of the ground at a gap (its normal tilted more than
        :data:`EDGE_NORMAL_TILT_MIN_DEG` from vertical), or with the floor of a gap. Gaps are
        named by the nearest gap edge (a wall) or the gap containing the point (the floor).
        A contact counts once the solver holds it.
        """
        if not self._obstacle_geom:
            return ()
        contacts = self._active_terrain_contacts()
        if not contacts:
            return ()
        con = self._contact_list              # current: _active_terrain_contacts() was just asked
        obstacle = self._obstacle_geom
        found: list[ObstacleStrike] = []
        normal_z: list[float] | None = None   # the contacts' normals' z, read once when a platform or slab asks
        for i, _, _, _, robot_geom, terrain_geom in contacts:
            what = obstacle.get(terrain_geom)
            if what is None:
                continue
            kind, name = what
            if kind in ("platform", "slab"):
                # Standing on a top (every tick of a platform start or landing) is no strike: its normal is read
                # alone, and the contact's position only for a strike.
                if normal_z is None:
                    normal_z = con.frame[:, 2].tolist()
                if not abs(normal_z[i]) < self._edge_normal_z_max:
                    continue
            pos = con.pos[i]
            if kind == "hurdle":
                label = f"hurdle '{name}'"
            elif kind == "platform":
                label = f"the edge of platform '{name}'"
            elif kind == "slab":
                label = f"the wall of gap {self._gap_name(float(pos[0]), wall=True)}"
            elif kind == "floor":
                label = f"the floor of gap {self._gap_name(float(pos[0]), wall=False)}"
            else:
                continue
            found.append(ObstacleStrike(part=self._part_name[robot_geom], obstacle=label,
                                        pos_world_m=(float(pos[0]), float(pos[1]), float(pos[2]))))
        return tuple(found)

    def _gap_name(self, x_m: float, wall: bool) -> str:
        """The quoted name of the terrain's gap nearest ``x_m`` (by its nearest edge for a wall, else
        the gap holding ``x_m`` first); ``''`` when the terrain lists no gap."""
        gaps = self.terrain.gaps
        if not gaps:
            return "''"

        def distance(g: Gap) -> float:
            edge = min(abs(x_m - g.x_min_m), abs(x_m - g.x_max_m))
            return 0.0 if not wall and g.x_min_m <= x_m <= g.x_max_m else edge

        return f"'{min(gaps, key=distance).name}'"
