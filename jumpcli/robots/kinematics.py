"""The legs' closed-form kinematics: forward, inverse, retraction (plain numpy; read from the model by
:func:`jumpcli.sim.measure.leg_geometry`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jumpcli.constants import N_FEET, N_JOINTS


@dataclass(frozen=True, eq=False)
class LegGeometry:
    """The legs' kinematic parameters, read from the model, for closed-form inverse kinematics.

    Per leg (robot-file order), trunk frame: ``abad_pos`` (4, 3) the abduction axis origin,
    ``lateral`` (4,) the signed y offset of the leg's plane from it (abduction link + knee offset),
    ``l1`` (4,) hip to knee, ``l2`` (4,) knee to the foot sphere's centre.

    The closed form works in *canonical* angles: abduction about +x, hip and knee about -y, so that a
    positive hip angle swings the foot forward. ``sign`` (12,) maps the MJCF's angles to them,
    ``canonical = sign * q``: +1 for an abduction about +x and a hip or knee about -y, -1 for their
    opposites (the Menagerie's hip and knee turn about +y). ``knee_branch`` (4,) is the sign of the
    knee's flexion in canonical angles (its range lies on one side of straight): +1 for both the
    Mini Cheetah (knee range [0.3, 2.7] about -y) and the Go1 ([-2.818, -0.888] about +y), whose
    knees both point backwards. ``canonical_range`` (12, 2) the joint ranges in canonical angles.
    The model must have this structure: each leg's abduction body a child of the trunk, the hip body
    its child at its y offset, the knee body straight below the hip, the foot straight below the knee,
    every joint at its body's origin, bodies unrotated.
    """

    abad_pos: np.ndarray
    lateral: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    sign: np.ndarray
    knee_branch: np.ndarray
    canonical_range: np.ndarray

    def __post_init__(self) -> None:
        # Per leg, as plain floats for inverse(): abad origin (3), lateral, l1, l2, the knee branch, the three
        # joints' signs and their canonical (lo, hi) ranges.
        legs = []
        for k in range(N_FEET):
            rng = self.canonical_range[3 * k:3 * k + 3].tolist()
            legs.append((*self.abad_pos[k].tolist(), float(self.lateral[k]), float(self.l1[k]), float(self.l2[k]),
                         float(self.knee_branch[k]), *self.sign[3 * k:3 * k + 3].tolist(), *rng[0], *rng[1], *rng[2]))
        object.__setattr__(self, "_scalar_legs", tuple(legs))
        # retract()'s constants, formed once as its formula forms them (the same numbers): the shortest leg it
        # allows, -l1, l1^2, l2^2, 2 l1 l2, and the canonical ranges' columns.
        l1, l2 = np.asarray(self.l1, dtype=float), np.asarray(self.l2, dtype=float)
        object.__setattr__(self, "_retract_consts", (
            float(np.max(np.abs(l1 - l2))) + 1e-6, -l1, l1 * l1, l2 * l2, 2.0 * l1 * l2,
            np.ascontiguousarray(self.canonical_range[:, 0], dtype=float),
            np.ascontiguousarray(self.canonical_range[:, 1], dtype=float)))

    @property
    def per_leg_table(self) -> np.ndarray:
        """(4, 16) per leg the floats the closed forms read: abduction origin (3), lateral offset, l1, l2, knee
        branch, the three joints' signs, their canonical (lo, hi) ranges (3 x 2); a new array (the compiled
        tracking tick's table, :mod:`jumpcli.control.kernels`)."""
        return np.array(self._scalar_legs, dtype=float)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) foot sphere centres in the trunk frame for joint angles ``q`` (12,).

        Plain float arithmetic, leg by leg (as :meth:`inverse`): per leg, in canonical angles,
        ``x = l1 sin q1 + l2 sin(q1 + q2)``, ``z = -l1 cos q1 - l2 cos(q1 + q2)``, then the abduction
        turns (lateral, z) about x; the abduction origin added.
        """
        out = []
        for (ax, ay, az, lat, l1, l2, _, s0, s1, s2, *_rng), (a0, a1, a2) in zip(
                self._scalar_legs, np.asarray(q, dtype=float).reshape(N_FEET, 3).tolist()):
            q0, q1, q2 = a0 * s0, a1 * s1, a2 * s2
            q12 = q1 + q2
            x = l1 * math.sin(q1) + l2 * math.sin(q12)
            z = -l1 * math.cos(q1) - l2 * math.cos(q12)
            c, s = math.cos(q0), math.sin(q0)
            out.append((ax + x, ay + (lat * c - z * s), az + (lat * s + z * c)))
        return np.array(out)

    def knees(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) knee axis centres in the trunk frame for joint angles ``q`` (12,): :meth:`forward`'s chain
        without the shank (``x = l1 sin q1``, ``z = -l1 cos q1`` in the leg's plane, then the abduction)."""
        out = []
        for (ax, ay, az, lat, l1, _l2, _, s0, s1, _s2, *_rng), (a0, a1, _a2) in zip(
                self._scalar_legs, np.asarray(q, dtype=float).reshape(N_FEET, 3).tolist()):
            q0, q1 = a0 * s0, a1 * s1
            x, z = l1 * math.sin(q1), -l1 * math.cos(q1)
            c, s = math.cos(q0), math.sin(q0)
            out.append((ax + x, ay + (lat * c - z * s), az + (lat * s + z * c)))
        return np.array(out)

    def jacobian(self, q: np.ndarray, offset_trunk_m: np.ndarray | None = None) -> np.ndarray:
        """(4, 3, 3) Jacobians in the trunk frame, m/rad: block k maps leg k's three joint velocities (the
        MJCF's angles: abduction, hip, knee) to the velocity, relative to the trunk, of the point of its
        shank at ``offset_trunk_m`` (3,; trunk frame, m; the same for every leg) from its foot sphere's
        centre (None: the centre; the contact point is ``R_world_trunk.T @ (0, 0, -radius)`` from it).
        ``J[k].T @ f`` (f in the trunk frame, N, acting at that point) is the joint torque (N m) that
        balances ``f``: the leg's statics, its own weight and inertia aside."""
        d = (0.0, 0.0, 0.0) if offset_trunk_m is None else tuple(float(v) for v in np.asarray(offset_trunk_m).reshape(3))
        return np.array(self._jacobian_rows(np.asarray(q, dtype=float).reshape(N_JOINTS).tolist(), d))

    def torque_maps(self, q: np.ndarray, R_world_trunk: np.ndarray, radius_m: float,
                    inv_torque_limit: np.ndarray) -> np.ndarray:
        """(4, 3, 3) per leg the map from a world-frame force at its contact point (N) to its joint torques
        times ``inv_torque_limit`` (12,; 1 / N m for fractions of the limits): ``diag(1/tau_max) J^T R^T``,
        :meth:`jacobian` at the contact point ``radius_m`` below the sphere's centre. Plain float
        arithmetic: the tracking controller calls it every tick."""
        return np.array(self._torque_map_rows(np.asarray(q, dtype=float).reshape(N_JOINTS).tolist(),
                                              np.asarray(R_world_trunk, dtype=float).reshape(3, 3).tolist(), radius_m,
                                              np.asarray(inv_torque_limit, dtype=float).reshape(N_JOINTS).tolist()))

    def stance_torque_maps(self, centres_trunk: np.ndarray, R_world_trunk: np.ndarray, radius_m: float,
                           inv_torque_limit: np.ndarray) -> np.ndarray:
        """(n, 4, 3, 3) :meth:`torque_maps` at the legs' :meth:`inverse` of ``centres_trunk`` (n, 4, 3; trunk
        frame) under ``R_world_trunk`` (n, 3, 3), pose by pose: the same arithmetic, the arrays converted once."""
        w = np.asarray(inv_torque_limit, dtype=float).reshape(N_JOINTS).tolist()
        return np.array([self._torque_map_rows(self._inverse_rows(c)[0], R, radius_m, w)
                         for c, R in zip(np.asarray(centres_trunk, dtype=float).reshape(-1, N_FEET, 3).tolist(),
                                         np.asarray(R_world_trunk, dtype=float).reshape(-1, 3, 3).tolist())])

    def _torque_map_rows(self, q: list[float], R: list, radius_m: float, w: list[float]) -> list:
        """:meth:`torque_maps` as nested sequences, from plain floats: ``q`` (12), ``R`` (3 x 3), ``w`` (12)."""
        d = (-radius_m * R[2][0], -radius_m * R[2][1], -radius_m * R[2][2])      # R^T (0, 0, -r)
        J = self._jacobian_rows(q, d)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        out = []
        for k, ((x0, x1, x2), (y0, y1, y2), (z0, z1, z2)) in enumerate(J):
            s0, s1, s2 = w[3 * k], w[3 * k + 1], w[3 * k + 2]
            # Row j: (R @ column j of J_k) / tau_max, column j = (x_j, y_j, z_j) in the trunk frame.
            out.append(((s0 * (r00 * x0 + r01 * y0 + r02 * z0), s0 * (r10 * x0 + r11 * y0 + r12 * z0),
                         s0 * (r20 * x0 + r21 * y0 + r22 * z0)),
                        (s1 * (r00 * x1 + r01 * y1 + r02 * z1), s1 * (r10 * x1 + r11 * y1 + r12 * z1),
                         s1 * (r20 * x1 + r21 * y1 + r22 * z1)),
                        (s2 * (r00 * x2 + r01 * y2 + r02 * z2), s2 * (r10 * x2 + r11 * y2 + r12 * z2),
                         s2 * (r20 * x2 + r21 * y2 + r22 * z2))))
        return out

    def _jacobian_rows(self, q: list[float], d: tuple[float, float, float]) -> list:
        """:meth:`jacobian` as nested sequences ``J[k][xyz][joint]`` (plain floats, leg by leg)."""
        d0, d1, d2 = d
        out = []
        for k, (ax, ay, az, lat, l1, l2, br, s0, s1, s2, *_rng) in enumerate(self._scalar_legs):
            q0, q1, q12 = s0 * q[3 * k], s1 * q[3 * k + 1], s1 * q[3 * k + 1] + s2 * q[3 * k + 2]
            c0, n0 = math.cos(q0), math.sin(q0)
            c1, n1, c12, n12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
            z = -l1 * c1 - l2 * c12
            dx1, dz1, dx2, dz2 = l1 * c1 + l2 * c12, l1 * n1 + l2 * n12, l2 * c12, l2 * n12
            # Canonical columns: abduction about +x, hip and knee about -y (turned by the abduction); the
            # offset point turns with the shank: each joint adds (its axis) x d.
            yx, yy = -c0 * d2 + n0 * d1, -n0 * d0                # (-y axis) x d, its x and y; z below
            col0 = (0.0, -lat * n0 - z * c0 - d2, lat * c0 - z * n0 + d1)
            col1 = (dx1 + yx, -dz1 * n0 + yy, dz1 * c0 + c0 * d0)
            col2 = (dx2 + yx, -dz2 * n0 + yy, dz2 * c0 + c0 * d0)
            out.append(((s0 * col0[0], s1 * col1[0], s2 * col2[0]), (s0 * col0[1], s1 * col1[1], s2 * col2[1]),
                        (s0 * col0[2], s1 * col1[2], s2 * col2[2])))
        return out

    def retract(self, q: np.ndarray, length_m: float) -> np.ndarray:
        """Joint angles (12,) with each leg shortened to at most ``length_m`` along its own line.

        The length is the hip-to-foot-centre distance in the leg's plane; the abduction angle and
        the line's direction (hip to foot) are kept, so the foot moves straight towards the
        hip: off the ground, without sweeping along it.
        """
        # The formula's operations with half the numpy calls (the takeoff's plan-end tick calls it once, its code
        # cold: ~170 us): the sines and cosines of both angles in one call each, the constants formed once,
        # np.clip's formula (maximum, then minimum) without its dispatch. The same numbers.
        min_length, neg_l1, l1_sq, l2_sq, two_l1_l2, lo, hi = self._retract_consts
        l1, l2 = self.l1, self.l2
        q = np.asarray(q, dtype=float).reshape(N_JOINTS) * self.sign
        q1, q2 = q[1::3], q[2::3]
        angles = np.empty(2 * N_FEET)
        angles[:N_FEET] = q1
        np.add(q1, q2, out=angles[N_FEET:])
        sin, cos = np.sin(angles), np.cos(angles)
        x = l1 * sin[:N_FEET] + l2 * sin[N_FEET:]
        z = neg_l1 * cos[:N_FEET] - l2 * cos[N_FEET:]
        length = np.minimum(np.hypot(x, z), max(float(length_m), min_length))
        cos_knee = (length * length - l1_sq - l2_sq) / two_l1_l2
        knee = self.knee_branch * np.arccos(np.minimum(np.maximum(cos_knee, -1.0), 1.0))
        out = np.empty(N_JOINTS)
        out[0::3] = q[0::3]
        out[1::3] = np.arctan2(x, -z) - np.arctan2(l2 * np.sin(knee), l1 + l2 * np.cos(knee))
        out[2::3] = knee
        return np.minimum(np.maximum(out, lo), hi) * self.sign

    def inverse(self, centres_trunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (12,) that put the foot sphere centres at ``centres_trunk`` (4, 3), trunk frame.

        Closed form, the knee flexed the way its range allows, the leg below its abduction axis. A
        target out of reach is pulled onto the reachable shell along the hip-to-target line and the
        angles are clipped into the joint ranges; the second value (4,) bool says which legs
        reached their target exactly. Plain float arithmetic, leg by leg: on 4 legs it is
        several times faster than numpy's per-call cost.
        """
        q_out, exact = self._inverse_rows(np.asarray(centres_trunk, dtype=float).reshape(N_FEET, 3).tolist())
        return np.array(q_out), np.array(exact)

    def _inverse_rows(self, centres_trunk: list) -> tuple[list[float], list[bool]]:
        """:meth:`inverse` as plain sequences, from the centres as nested floats (4 x 3)."""
        q_out: list[float] = []
        exact: list[bool] = []
        for (ax, ay, az, d, l1, l2, br, s0, s1, s2, lo0, hi0, lo1, hi1, lo2, hi2), (px, py, pz) in zip(
                self._scalar_legs, centres_trunk):
            px, py, pz = px - ax, py - ay, pz - az
            r2 = py * py + pz * pz
            z_plane = -math.sqrt(max(r2 - d * d, 0.0))
            q0 = (math.atan2(pz, py) - math.atan2(z_plane, d) + math.pi) % (2.0 * math.pi) - math.pi
            length = math.hypot(px, z_plane)
            length_ok = min(max(length, abs(l1 - l2) + 1e-9), l1 + l2 - 1e-9)
            cos_knee = (length_ok * length_ok - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
            q2 = br * math.acos(min(max(cos_knee, -1.0), 1.0))
            q1 = math.atan2(px, -z_plane) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
            c0, c1, c2 = min(max(q0, lo0), hi0), min(max(q1, lo1), hi1), min(max(q2, lo2), hi2)
            q_out += (s0 * c0, s1 * c1, s2 * c2)
            exact.append(abs(length - length_ok) < 1e-9 and r2 >= d * d and c0 == q0 and c1 == q1 and c2 == q2)
        return q_out, exact
