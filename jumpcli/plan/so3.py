"""The rotation group SO(3): hat/vee, exponential, logarithm, Jacobians, interpolation.

Conventions:
- A rotation matrix ``R`` maps body-frame vectors to the world frame (``x_world = R x_body``).
- ``hat(a) @ b == np.cross(a, b)``; ``vee`` is its inverse on skew matrices.
- ``exp(phi)`` is the rotation by ``|phi|`` rad about ``phi / |phi|``; ``log`` is its
  principal inverse: the returned angle ``|phi|`` lies in ``[0, pi]``.
- Perturbations are right-multiplied (body frame): ``R exp(eps^)``. The right Jacobian
  ``J_r`` satisfies ``exp(phi + d) ~= exp(phi) exp((J_r(phi) d)^)``.

Every function is vectorised over leading axes: vectors are ``(..., 3)``, matrices
``(..., 3, 3)``. Angles are in rad.

:func:`exp` of a single ``(3,)`` vector and :func:`log` of a single ``(3, 3)`` matrix
take a scalar path (plain float arithmetic, the same formulas and branches): numpy's
fixed cost per call dominates on arrays this small, and a control tick calls ``log``
once. The two paths agree to rounding (tests/test_so3.py).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "cross3",
    "hat",
    "vee",
    "exp",
    "log",
    "log_rows",
    "angle",
    "rotation_about_axis",
    "rot_x",
    "rot_y",
    "rot_z",
    "interpolate",
    "right_jacobian",
    "right_jacobian_inv",
]

# Below this angle [rad] the closed forms are replaced by their Taylor series: the
# series truncation error there (~theta^6) is far below machine precision.
_SMALL_ANGLE_RAD = 1e-4
# Above this angle [rad] log reads the axis from the symmetric part of R: the skew
# part carries 2 sin(theta) ~ (pi - theta), so dividing by it loses all precision
# near pi, while the symmetric part carries (1 - cos theta) ~ 2 there.
_NEAR_PI_SWITCH_RAD = 2.0


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of two (3,) vectors, written out in plain floats: the same operations, so the same
    numbers, without np.cross's per-call overhead (several times the arithmetic at this size)."""
    a0, a1, a2 = np.asarray(a, dtype=float).tolist()
    b0, b1, b2 = np.asarray(b, dtype=float).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of ``v``: ``hat(v) @ b == cross(v, b)``.

    Args:
        v: (..., 3) vector.

    Returns:
        (..., 3, 3) skew-symmetric matrix.
    """
    v = np.asarray(v, dtype=float)
    if v.shape[-1] != 3:
        raise ValueError(f"hat: expected (..., 3), got {v.shape}")
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    # Written entry by entry into zeros: the same matrix as stacking the rows, in a third of the numpy calls.
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -z
    out[..., 0, 2] = y
    out[..., 1, 0] = z
    out[..., 1, 2] = -x
    out[..., 2, 0] = -y
    out[..., 2, 1] = x
    return out


def vee(m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat`, reading the skew part of ``m`` (``vee(hat(v)) == v``).

    Uses the antisymmetrised entries, so a slightly non-skew input is projected
    onto the skew matrices rather than read from one triangle only.

    Args:
        m: (..., 3, 3) matrix.

    Returns:
        (..., 3) vector.
    """
    m = np.asarray(m, dtype=float)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"vee: expected (..., 3, 3), got {m.shape}")
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def exp(phi: np.ndarray) -> np.ndarray:
    """Exponential map (Rodrigues): rotation vector [rad] -> rotation matrix.

    Args:
        phi: (..., 3) rotation vector; angle ``|phi|`` rad about ``phi / |phi|``.

    Returns:
        (..., 3, 3) rotation matrix.
    """
    phi = np.asarray(phi, dtype=float)
    if phi.shape == (3,):
        R = _exp_single(phi)
        if R is not None:
            return R
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE_RAD
    safe = np.where(small, 1.0, theta)
    # sin(t)/t and (1 - cos t)/t^2; the latter as 2 sin^2(t/2)/t^2 to avoid cancellation.
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, 2.0 * np.sin(0.5 * safe) ** 2 / safe**2)
    k = hat(phi)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def _exp_single(phi: np.ndarray) -> np.ndarray | None:
    """:func:`exp` of one (3,) vector in float arithmetic; None if it is not finite (left to numpy)."""
    x, y, z = phi.tolist()
    theta2 = x * x + y * y + z * z
    if not math.isfinite(theta2):
        return None
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE_RAD:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        half_sin = math.sin(0.5 * theta)
        a, b = math.sin(theta) / theta, 2.0 * (half_sin * half_sin) / (theta * theta)
    # I + a phi^ + b phi^2, with phi^2 = phi phi^T - theta^2 I written out entry by entry.
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array([
        [1.0 + b * (-zz - yy), a * -z + b * xy, a * y + b * xz],
        [a * z + b * xy, 1.0 + b * (-zz - xx), a * -x + b * yz],
        [a * -y + b * xz, a * x + b * yz, 1.0 + b * (-yy - xx)],
    ])


def angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle of ``R`` in ``[0, pi]`` rad, accurate over the whole range.

    ``atan2(|skew part|, (trace - 1) / 2)`` rather than ``arccos`` of the trace,
    whose derivative is infinite at 0 and pi.

    Args:
        R: (..., 3, 3) rotation matrix.

    Returns:
        (...) angle [rad].
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        single = _vee_angle_single(R)
        if single is not None:
            return np.float64(single[3])
    s = np.linalg.norm(vee(R), axis=-1)  # = sin(theta)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)  # = cos(theta)
    return np.arctan2(s, c)


def log(R: np.ndarray) -> np.ndarray:
    """Logarithm map: rotation matrix -> rotation vector [rad] with angle in ``[0, pi]``.

    Robust at and near both singular points:
    - near 0 the factor ``theta / sin(theta)`` is replaced by its series;
    - near pi the axis is read from the symmetric part
      ``(R + R^T)/2 = cos(theta) I + (1 - cos(theta)) a a^T`` and only its sign from
      the (small but correctly signed) skew part ``sin(theta) a``. At exactly pi the
      sign is arbitrary, as both ``+pi a`` and ``-pi a`` are the same rotation.

    Args:
        R: (..., 3, 3) rotation matrix.

    Returns:
        (..., 3) rotation vector ``phi`` with ``exp(phi) == R``.
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        phi = _log_single(R)
        if phi is not None:
            return phi
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"log: expected (..., 3, 3), got {R.shape}")
    skew = vee(R)  # = sin(theta) a
    theta = angle(R)

    # Generic and small-angle branch: phi = theta / sin(theta) * skew.
    small = theta < _SMALL_ANGLE_RAD
    sin_theta = np.sin(np.where(small, 1.0, theta))
    factor = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, sin_theta))
    phi = factor[..., None] * skew

    near_pi = theta > _NEAR_PI_SWITCH_RAD
    if np.any(near_pi):
        Rn = R[near_pi]
        cos_n = np.cos(theta[near_pi])
        sym = 0.5 * (Rn + np.swapaxes(Rn, -1, -2))
        aat = (sym - cos_n[:, None, None] * np.eye(3)) / (1.0 - cos_n)[:, None, None]
        # Column k of a a^T is a_k a; the one with the largest a_k^2 is best conditioned.
        k = np.argmax(np.diagonal(aat, axis1=-2, axis2=-1), axis=-1)
        col = aat[np.arange(len(k)), :, k]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sign = np.where(np.sum(axis * skew[near_pi], axis=-1) < 0.0, -1.0, 1.0)
        phi[near_pi] = (sign * theta[near_pi])[:, None] * axis
    return phi


def _vee_angle_single(R: np.ndarray) -> tuple[float, float, float, float, list[list[float]]] | None:
    """``vee(R)`` and :func:`angle` of one (3, 3) matrix in float arithmetic, step by step as the vectorised
    code (the same numbers), with ``R``'s rows as lists; None if ``R`` is not finite (left to numpy)."""
    return _vee_angle_rows(R.tolist())


def _vee_angle_rows(rows: list[list[float]]) -> tuple[float, float, float, float, list[list[float]]] | None:
    """:func:`_vee_angle_single` of a matrix given as its rows (3 sequences of 3 floats)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    if not math.isfinite(r00 + r01 + r02 + r10 + r11 + r12 + r20 + r21 + r22):
        return None
    sx, sy, sz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)  # vee(R) = sin(theta) a
    # numpy's arctan2 on floats (0.5 us) rather than math.atan2: numpy may use its own SIMD
    # arctan2 (it does with AVX-512), 1 ulp off libm's in some 8 % of cases, and a 1-ulp change in
    # eta moves the VBOC's QP answer by up to ~1e-5 N; this keeps both paths' angle identical.
    theta = float(np.arctan2(math.sqrt(sx * sx + sy * sy + sz * sz), 0.5 * (r00 + r11 + r22 - 1.0)))
    return sx, sy, sz, theta, rows


def _log_single(R: np.ndarray) -> np.ndarray | None:
    """:func:`log` of one (3, 3) matrix in float arithmetic, step by step as the vectorised code.

    Returns None (the caller then takes the vectorised path) for a non-finite matrix or
    one so far from a rotation that the near-pi axis is undefined.
    """
    phi = log_rows(R.tolist())
    return None if phi is None else np.array(phi)


def log_rows(rows: list[list[float]]) -> tuple[float, float, float] | None:
    """:func:`log` of one rotation matrix given as its rows (3 sequences of 3 plain floats), as plain floats:
    the same numbers, for a caller working in float arithmetic (no arrays either way). None where
    :func:`log` takes its vectorised path (a non-finite matrix, or one so far from a rotation that the
    near-pi axis is undefined): call :func:`log` on the array then."""
    single = _vee_angle_rows(rows)
    if single is None:
        return None
    sx, sy, sz, theta, ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)) = single
    if theta > _NEAR_PI_SWITCH_RAD:
        cos_t = math.cos(theta)
        d = 1.0 - cos_t
        # Diagonal of a a^T; the column k with the largest a_k^2 (the first on ties, as argmax).
        diag = ((r00 - cos_t) / d, (r11 - cos_t) / d, (r22 - cos_t) / d)
        k = diag.index(max(diag))
        if k == 0:
            col = (diag[0], 0.5 * (r10 + r01) / d, 0.5 * (r20 + r02) / d)
        elif k == 1:
            col = (0.5 * (r01 + r10) / d, diag[1], 0.5 * (r21 + r12) / d)
        else:
            col = (0.5 * (r02 + r20) / d, 0.5 * (r12 + r21) / d, diag[2])
        norm = math.sqrt(col[0] * col[0] + col[1] * col[1] + col[2] * col[2])
        if not norm > 0.0:
            return None
        ax, ay, az = col[0] / norm, col[1] / norm, col[2] / norm
        signed = -theta if ax * sx + ay * sy + az * sz < 0.0 else theta
        return signed * ax, signed * ay, signed * az
    factor = 1.0 + theta * theta / 6.0 if theta < _SMALL_ANGLE_RAD else theta / math.sin(theta)
    return factor * sx, factor * sy, factor * sz


def rotation_about_axis(axis: np.ndarray, angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotation by ``angle_rad`` about ``axis`` (need not be unit; must be non-zero).

    Args:
        axis: (..., 3) rotation axis.
        angle_rad: (...) or scalar angle [rad], right-hand rule.

    Returns:
        (..., 3, 3) rotation matrix.
    """
    axis = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm == 0.0):
        raise ValueError("rotation_about_axis: zero axis")
    return exp(axis / norm * np.asarray(angle_rad, dtype=float)[..., None])


def rot_x(angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotation by ``angle_rad`` [rad] about the x axis; (..., 3, 3)."""
    return rotation_about_axis(np.array([1.0, 0.0, 0.0]), angle_rad)


def rot_y(angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotation by ``angle_rad`` [rad] about the y axis; (..., 3, 3)."""
    return rotation_about_axis(np.array([0.0, 1.0, 0.0]), angle_rad)


def rot_z(angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotation by ``angle_rad`` [rad] about the z axis; (..., 3, 3)."""
    return rotation_about_axis(np.array([0.0, 0.0, 1.0]), angle_rad)


def interpolate(R0: np.ndarray, R1: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Geodesic interpolation ``R0 exp(s log(R0^T R1))``: ``R0`` at s=0, ``R1`` at s=1.

    Follows the shortest arc (relative angle <= pi) at constant angular rate in s.
    At a relative angle of exactly pi the arc's direction is arbitrary.

    Args:
        R0: (..., 3, 3) start rotation.
        R1: (..., 3, 3) end rotation.
        s: (...) or scalar interpolation parameter, usually in [0, 1].

    Returns:
        (..., 3, 3) interpolated rotation.
    """
    R0 = np.asarray(R0, dtype=float)
    delta = log(np.swapaxes(R0, -1, -2) @ np.asarray(R1, dtype=float))
    return R0 @ exp(np.asarray(s, dtype=float)[..., None] * delta)


def right_jacobian(phi: np.ndarray) -> np.ndarray:
    """Right Jacobian ``J_r(phi)``: ``exp(phi + d) ~= exp(phi) exp((J_r(phi) d)^)``.

    ``J_r = I - (1 - cos t)/t^2 phi^ + (t - sin t)/t^3 phi^2`` with ``t = |phi|``.

    Args:
        phi: (..., 3) rotation vector [rad].

    Returns:
        (..., 3, 3) Jacobian (dimensionless).
    """
    phi = np.asarray(phi, dtype=float)
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE_RAD
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta2 / 24.0, 2.0 * np.sin(0.5 * safe) ** 2 / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / safe**3)
    k = hat(phi)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye - a[..., None, None] * k + b[..., None, None] * (k @ k)


def right_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian: ``d/dt log(R) = J_r^-1(log R) w`` for ``R' = R w^``.

    ``J_r^-1 = I + phi^/2 + (1/t^2 - (1 + cos t)/(2 t sin t)) phi^2``; singular at
    ``t = 2 pi`` only, so fine on the principal range ``[0, pi]``.

    Args:
        phi: (..., 3) rotation vector [rad], ``|phi| < 2 pi``.

    Returns:
        (..., 3, 3) inverse Jacobian (dimensionless).
    """
    phi = np.asarray(phi, dtype=float)
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE_RAD
    safe = np.where(small, 1.0, theta)
    # (1 + cos t) / (2 t sin t) = cot(t/2) / (2 t): no cancellation in the half-angle form.
    c = np.where(small, 1.0 / 12.0 + theta2 / 720.0, 1.0 / safe**2 - 0.5 / (safe * np.tan(0.5 * safe)))
    k = hat(phi)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + 0.5 * k + c[..., None, None] * (k @ k)
