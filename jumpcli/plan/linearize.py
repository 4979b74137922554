"""Variational-based linearisation of the SRB dynamics on SO(3) (docs/method.md section 3).

The tracking controller regulates the error between the robot and the plan in
these coordinates (the error state ``s``, 24 entries, and the control ``du``, 12):

    s  = [dp (3), eta (3), dv (3), dw (3), dp_1 .. dp_4 (12)]
    dp   = p - p_d                 COM position error, world frame [m]
    eta  = log(R_d^T R)            attitude error, body frame of the plan [rad]
    dv   = v - v_d                 COM velocity error, world frame [m/s]
    dw   = w - w_d                 angular velocity error, both in their own body frame [rad/s]
    dp_i = p_i - p_i,d             foot position error, world frame [m]
    du_i = f_i - f_i,d             ground force on the robot, world frame [N]

Feet follow the robot file's leg order (the Mini Cheetah's: FR, FL, HR, HL).

About the angular-velocity error: ``dw = w - w_d`` subtracts two body-frame rates
expressed in *different* body frames (the robot's and the plan's). This is the
convention of Chignoli & Wensing, and it is what puts the term ``-w_d^ eta`` into the
attitude row: from ``d/dt (R_d^T R) = -w_d^ (R_d^T R) + (R_d^T R) w^`` one gets, to
first order, ``eta' = -w_d^ eta + dw``. (With ``dw = w - R^T R_d w_d`` instead, the row
would be ``eta' = dw``; we do not use that definition.)

Linearising the SRB dynamics

    p' = v,  R' = R w^,  v' = sum_i f_i / m + g,
    I w' = R^T sum_i (p_i - p) x f_i - w x I w,  p_i' = p_i,d'  (feet move with the plan)

about the plan with ``R = R_d exp(eta^)`` gives ``s' = A s + B du`` with

    dp'   = dv
    eta'  = -w_d^ eta + dw
    dv'   = (1/m) sum_i du_i
    dw'   = I^-1 [ tau_B,d^ eta + R_d^T sum_i f_i,d^ (dp - dp_i)
                   + R_d^T sum_i r_i,d^ du_i + ((I w_d)^ - w_d^ I) dw ]
    dp_i' = 0

where ``r_i,d = p_i,d - p_d`` and ``tau_B,d = R_d^T sum_i r_i,d x f_i,d``. A foot not in
contact carries no force: its planned force is taken as zero and its column block of
``B`` is zero. The signs were confirmed against central finite differences of an
independent nonlinear implementation on the manifold (``tests/test_linearize.py``).

The affine residual ``s'(0, 0)`` is zero only if the plan satisfies the same dynamics;
the controller ignores it, as in the paper.
"""

from __future__ import annotations

import functools

import numpy as np

from jumpcli.plan import so3
from jumpcli.constants import N_FEET

__all__ = [
    "N_STATE",
    "N_CONTROL",
    "IDX_POS",
    "IDX_ETA",
    "IDX_VEL",
    "IDX_OMEGA",
    "IDX_FEET",
    "foot_state_slice",
    "foot_control_slice",
    "error_state",
    "linearize",
    "linearize_trajectory",
]

N_STATE: int = 12 + 3 * N_FEET
N_CONTROL: int = 3 * N_FEET

IDX_POS = slice(0, 3)
IDX_ETA = slice(3, 6)
IDX_VEL = slice(6, 9)
IDX_OMEGA = slice(9, 12)
IDX_FEET = slice(12, N_STATE)


def foot_state_slice(i: int) -> slice:
    """Slice of foot ``i``'s position error ``dp_i`` in the error state ``s``."""
    return slice(12 + 3 * i, 15 + 3 * i)


def foot_control_slice(i: int) -> slice:
    """Slice of foot ``i``'s force error ``du_i`` in the control ``du``."""
    return slice(3 * i, 3 * i + 3)


def _check_shape(name: str, arr: np.ndarray, tail: tuple[int, ...]) -> None:
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail):] != tail:
        raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, tail))}), got {arr.shape}")


# Argument shapes of an unbatched error_state call, which takes the fast path.
_UNBATCHED_SHAPES = ((3,), (3, 3), (3,), (3,), (N_FEET, 3), (3,), (3, 3), (3,), (3,), (N_FEET, 3))
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


def _plan_error_offset(p_d: np.ndarray, v_d: np.ndarray, w_d_body: np.ndarray, feet_d: np.ndarray) -> np.ndarray:
    """(..., 24) the plan's part of the error state, ``[p_d, 0, v_d, w_d, feet_d]``: ``s = x - offset``
    in every block but ``eta``, for a robot state packed the same way.

    Args:
        p_d: (..., 3) planned COM position, world [m].
        v_d: (..., 3) planned COM velocity, world [m/s].
        w_d_body: (..., 3) planned angular velocity, plan body frame [rad/s].
        feet_d: (..., 4, 3) planned foot positions, world [m].
    """
    p_d, v_d, w_d, feet_d = (np.asarray(a, dtype=float) for a in (p_d, v_d, w_d_body, feet_d))
    flat_feet = feet_d.reshape(feet_d.shape[:-2] + (3 * N_FEET,))
    return np.concatenate([p_d, np.zeros_like(p_d), v_d, w_d, flat_feet], axis=-1)


def _error_state_single(p: np.ndarray, R: np.ndarray, v: np.ndarray, w_body: np.ndarray, feet: np.ndarray,
                        offset: np.ndarray, R_d_T: np.ndarray) -> np.ndarray:
    """:func:`error_state` of one robot state, all arguments float arrays of the unbatched shapes.

    ``offset`` is the plan's :func:`_plan_error_offset` (24,) and ``R_d_T`` its ``R_d^T``; a
    controller precomputes both per plan sample. Bit-identical to the batched path but for
    ``eta``, which :func:`jumpcli.plan.so3.log` computes on its scalar path.
    """
    # offset is zero in the eta block, so s there is exactly log(R_d^T R).
    s = np.concatenate((p, so3.log(R_d_T @ R), v, w_body, feet.ravel()))
    s -= offset
    return s


def error_state(
    p: np.ndarray,
    R: np.ndarray,
    v: np.ndarray,
    w_body: np.ndarray,
    feet: np.ndarray,
    p_d: np.ndarray,
    R_d: np.ndarray,
    v_d: np.ndarray,
    w_d_body: np.ndarray,
    feet_d: np.ndarray,
) -> np.ndarray:
    """Error state ``s`` of the robot about the plan (see the module docstring).

    Vectorised over leading axes (all arguments must broadcast together).

    Args:
        p: (..., 3) COM position, world [m].
        R: (..., 3, 3) body-to-world rotation.
        v: (..., 3) COM velocity, world [m/s].
        w_body: (..., 3) angular velocity, robot body frame [rad/s].
        feet: (..., 4, 3) foot positions, world [m].
        p_d, R_d, v_d, w_d_body, feet_d: the same quantities of the plan.

    Returns:
        (..., 24) ``[p - p_d, log(R_d^T R), v - v_d, w - w_d, feet - feet_d]``;
        ``dw`` is the plain difference of the two body-frame rates.
    """
    arrays = [np.asarray(a, dtype=float) for a in (p, R, v, w_body, feet, p_d, R_d, v_d, w_d_body, feet_d)]
    p, R, v, w_body, feet, p_d, R_d, v_d, w_d_body, feet_d = arrays
    if all(arr.shape == shape for arr, shape in zip(arrays, _UNBATCHED_SHAPES)):
        return _error_state_single(p, R, v, w_body, feet, np.concatenate((p_d, _ZERO3, v_d, w_d_body, feet_d.ravel())),
                                   R_d.T)
    for name, arr, tail in (
        ("p", p, (3,)), ("R", R, (3, 3)), ("v", v, (3,)), ("w_body", w_body, (3,)),
        ("feet", feet, (N_FEET, 3)), ("p_d", p_d, (3,)), ("R_d", R_d, (3, 3)), ("v_d", v_d, (3,)),
        ("w_d_body", w_d_body, (3,)), ("feet_d", feet_d, (N_FEET, 3)),
    ):
        _check_shape(name, arr, tail)
    eta = so3.log(np.swapaxes(R_d, -1, -2) @ R)
    dfeet = feet - feet_d
    dfeet = dfeet.reshape(dfeet.shape[:-2] + (3 * N_FEET,))
    parts = [p - p_d, eta, v - v_d, w_body - w_d_body, dfeet]
    lead = np.broadcast_shapes(*(x.shape[:-1] for x in parts))
    return np.concatenate([np.broadcast_to(x, lead + x.shape[-1:]) for x in parts], axis=-1)


def linearize(
    p_d: np.ndarray,
    R_d: np.ndarray,
    v_d: np.ndarray,
    w_d_body: np.ndarray,
    feet_d: np.ndarray,
    f_d: np.ndarray,
    contact: np.ndarray,
    mass_kg: float,
    inertia_body: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``A``, ``B`` of ``s' = A s + B du`` at one plan sample (docs/method.md section 3).

    Args:
        p_d: (3,) planned COM position, world [m].
        R_d: (3, 3) planned body-to-world rotation.
        v_d: (3,) planned COM velocity, world [m/s]. It does not enter ``A`` or ``B``
            (the dynamics are linear in v); it is accepted so a whole plan sample can
            be passed.
        w_d_body: (3,) planned angular velocity, plan body frame [rad/s].
        feet_d: (4, 3) planned foot positions, world [m].
        f_d: (4, 3) planned ground forces on the robot, world [N]; ignored (taken as
            zero) for feet not in contact.
        contact: (4,) bool, foot in contact.
        mass_kg: total mass [kg].
        inertia_body: (3, 3) SRB inertia about the COM, body frame [kg m^2].

    Returns:
        ``A`` (24, 24) [1/s or 1/s^2 per row block] and ``B`` (24, 12).
    """
    A, B = linearize_trajectory(
        np.asarray(p_d, dtype=float)[None],
        np.asarray(R_d, dtype=float)[None],
        np.asarray(v_d, dtype=float)[None],
        np.asarray(w_d_body, dtype=float)[None],
        np.asarray(feet_d, dtype=float)[None],
        np.asarray(f_d, dtype=float)[None],
        np.asarray(contact, dtype=bool)[None],
        mass_kg,
        inertia_body,
    )
    return A[0], B[0]


@functools.lru_cache(maxsize=16)
def _checked_inverse(inertia_bytes: bytes) -> np.ndarray:
    """The inverse (3, 3) of the inertia whose float64 bytes are given, checked symmetric positive definite
    once per robot (every replan linearises about the same one); read-only."""
    inertia = np.frombuffer(inertia_bytes, dtype=float).reshape(3, 3)
    if not np.allclose(inertia, inertia.T) or np.any(np.linalg.eigvalsh(inertia) <= 0.0):
        raise ValueError("inertia_body must be symmetric positive definite")
    inv = np.linalg.inv(inertia)
    inv.setflags(write=False)
    return inv


def linearize_trajectory(
    p_d: np.ndarray,
    R_d: np.ndarray,
    v_d: np.ndarray,
    w_d_body: np.ndarray,
    feet_d: np.ndarray,
    f_d: np.ndarray,
    contact: np.ndarray,
    mass_kg: float,
    inertia_body: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`linearize` at every sample of a plan, vectorised over the time axis.

    Args:
        p_d: (N, 3) planned COM positions, world [m].
        R_d: (N, 3, 3) planned body-to-world rotations.
        v_d: (N, 3) planned COM velocities, world [m/s] (unused, see :func:`linearize`).
        w_d_body: (N, 3) planned angular velocities, plan body frame [rad/s].
        feet_d: (N, 4, 3) planned foot positions, world [m].
        f_d: (N, 4, 3) planned ground forces on the robot, world [N].
        contact: (N, 4) or (4,) bool, foot in contact.
        mass_kg: total mass [kg].
        inertia_body: (3, 3) SRB inertia about the COM, body frame [kg m^2].

    Returns:
        ``A`` (N, 24, 24) and ``B`` (N, 24, 12).
    """
    p_d = np.asarray(p_d, dtype=float)
    R_d = np.asarray(R_d, dtype=float)
    v_d = np.asarray(v_d, dtype=float)
    w_d = np.asarray(w_d_body, dtype=float)
    feet_d = np.asarray(feet_d, dtype=float)
    f_d = np.asarray(f_d, dtype=float)
    inertia = np.asarray(inertia_body, dtype=float)
    if p_d.ndim != 2:
        raise ValueError(f"p_d: expected shape (N, 3), got {p_d.shape}")
    n = p_d.shape[0]
    for name, arr, shape in (
        ("p_d", p_d, (n, 3)), ("R_d", R_d, (n, 3, 3)), ("v_d", v_d, (n, 3)), ("w_d_body", w_d, (n, 3)),
        ("feet_d", feet_d, (n, N_FEET, 3)), ("f_d", f_d, (n, N_FEET, 3)), ("inertia_body", inertia, (3, 3)),
    ):
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    contact = np.broadcast_to(np.asarray(contact, dtype=bool), (n, N_FEET))
    if not mass_kg > 0.0:
        raise ValueError(f"mass_kg must be positive, got {mass_kg}")
    inertia_inv = _checked_inverse(inertia.tobytes())

    eye3 = np.eye(3)
    Rt = np.swapaxes(R_d, -1, -2)  # world -> plan body
    f_eff = f_d * contact[..., None]  # swing feet push nothing
    r = feet_d - p_d[:, None, :]  # COM -> foot lever arms, world
    tau_body = np.einsum("nij,nj->ni", Rt, np.cross(r, f_eff).sum(axis=1))
    M_w = inertia_inv @ Rt  # (N, 3, 3): world torque -> body angular acceleration

    A = np.zeros((n, N_STATE, N_STATE))
    A[:, IDX_POS, IDX_VEL] = eye3
    A[:, IDX_ETA, IDX_ETA] = -so3.hat(w_d)
    A[:, IDX_ETA, IDX_OMEGA] = eye3
    # R^T = exp(-eta^) R_d^T ~ (I - eta^) R_d^T, so R^T tau ~ tau_B + tau_B^ eta.
    A[:, IDX_OMEGA, IDX_ETA] = inertia_inv @ so3.hat(tau_body)
    # (r_i + dp_i - dp) x f_i = r_i x f_i + f_i^ (dp - dp_i).
    f_hat = so3.hat(f_eff)  # (N, 4, 3, 3)
    A[:, IDX_OMEGA, IDX_POS] = M_w @ f_hat.sum(axis=1)
    for i in range(N_FEET):
        A[:, IDX_OMEGA, foot_state_slice(i)] = -M_w @ f_hat[:, i]
    # -(w x I w) linearised: -(dw x I w_d) - (w_d x I dw) = ((I w_d)^ - w_d^ I) dw.
    A[:, IDX_OMEGA, IDX_OMEGA] = inertia_inv @ (so3.hat(w_d @ inertia.T) - so3.hat(w_d) @ inertia)

    B = np.zeros((n, N_STATE, N_CONTROL))
    r_hat = so3.hat(r)  # (N, 4, 3, 3)
    for i in range(N_FEET):
        on = contact[:, i, None, None]
        B[:, IDX_VEL, foot_control_slice(i)] = np.where(on, eye3 / mass_kg, 0.0)
        B[:, IDX_OMEGA, foot_control_slice(i)] = np.where(on, M_w @ r_hat[:, i], 0.0)
    return A, B
