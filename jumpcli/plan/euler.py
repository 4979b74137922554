"""Euler-angle sequences for the planner's orientation coordinates.

The planner's SRB state uses Euler angles (docs/method.md sec. 1). They are singular
where the middle angle is +-90 deg, so the sequence is chosen per motion with the
motion's rotation axis FIRST: a yaw spin uses "zyx", a pitch flip "yxz", a
barrel roll "xyz". The middle angle then stays near zero through takeoff.

Sequences are intrinsic: ``R = R_a(t1) R_b(t2) R_c(t3)`` with axes a, b, c a
permutation of x, y, z, R body-to-world. Symbolic builders use CasADi (so the
NLP gets exact derivatives); :func:`euler_from_rotation` is its numpy inverse.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

_AXIS = {"x": 0, "y": 1, "z": 2}
SEQUENCES: tuple[str, ...] = ("zyx", "yxz", "xyz", "zxy", "yzx", "xzy")


def sequence_for_axis(axis_body: np.ndarray) -> str:
    """The sequence whose first axis is the dominant component of ``axis_body`` (3,)."""
    first = int(np.argmax(np.abs(np.asarray(axis_body, dtype=float))))
    return {0: "xyz", 1: "yxz", 2: "zyx"}[first]


def _parity(seq: str) -> float:
    a, b, c = (_AXIS[ch] for ch in seq)
    return 1.0 if (a, b, c) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0


def _elementary(axis: int, angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    if axis == 0:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if axis == 1:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def rotation_sym(theta: ca.SX, seq: str) -> ca.SX:
    """Body-to-world rotation (3, 3) of Euler angles ``theta`` (3,) in ``seq`` (symbolic)."""
    a, b, c = (_AXIS[ch] for ch in seq)
    return _elementary(a, theta[0]) @ _elementary(b, theta[1]) @ _elementary(c, theta[2])


def rates_from_body_omega_sym(theta: ca.SX, omega_body: ca.SX, seq: str) -> ca.SX:
    """Euler-angle rates (3,) from body-frame angular velocity (3,): Theta' = E(Theta)^-1 w.

    ``w = E(Theta) Theta'`` with columns ``Rc^T Rb^T e_a``, ``Rc^T e_b``, ``e_c``. The
    inverse is written through the adjugate so the expression stays small.
    """
    a, b, c = (_AXIS[ch] for ch in seq)
    eye = ca.SX.eye(3)
    rb_t = _elementary(b, theta[1]).T
    rc_t = _elementary(c, theta[2]).T
    cols = [rc_t @ rb_t @ eye[:, a], rc_t @ eye[:, b], eye[:, c]]
    E = ca.horzcat(*cols)
    return _solve3(E, omega_body)


def _solve3(M: ca.SX, rhs: ca.SX) -> ca.SX:
    """Solve the 3x3 system M x = rhs symbolically by Cramer's rule."""
    det = ca.det(M)
    out = []
    for j in range(3):
        Mj = ca.horzcat(*[rhs if k == j else M[:, k] for k in range(3)])
        out.append(ca.det(Mj) / det)
    return ca.vertcat(*out)


def euler_from_rotation(R: np.ndarray, seq: str) -> np.ndarray:
    """Euler angles (..., 3) in ``seq`` of rotation matrices (..., 3, 3); middle angle in [-pi/2, pi/2]. A stack
    gets each matrix's angles to the bit (the same elementwise operations), in one pass."""
    a, b, c = (_AXIS[ch] for ch in seq)
    s = _parity(seq)
    R = np.asarray(R, dtype=float)
    if R.ndim > 2:
        return np.stack([np.arctan2(-s * R[..., b, c], R[..., c, c]), np.arcsin(np.clip(s * R[..., a, c], -1.0, 1.0)),
                         np.arctan2(-s * R[..., a, b], R[..., a, a])], axis=-1)
    t2 = float(np.arcsin(np.clip(s * R[a, c], -1.0, 1.0)))
    t1 = float(np.arctan2(-s * R[b, c], R[c, c]))
    t3 = float(np.arctan2(-s * R[a, b], R[a, a]))
    return np.array([t1, t2, t3])


def unwrap_euler(angles: np.ndarray) -> np.ndarray:
    """Make a (N, 3) Euler-angle path continuous (removes 2 pi jumps between samples)."""
    return np.unwrap(np.asarray(angles, dtype=float), axis=0)
