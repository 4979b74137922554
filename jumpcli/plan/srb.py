"""Single-rigid-body dynamics of the lumped robot (docs/method.md sec. 1), written once.

State ``x`` (12,) = [p (world, m), Theta (Euler angles in ``seq``, rad), v (world, m/s),
w (body frame, rad/s)]. Inputs: foot positions (4, 3) and ground reaction forces
(4, 3), world frame, the force the ground applies on the robot.

    p' = v,  Theta' = E(Theta)^-1 w,  v' = sum f / m + g,
    w' = I^-1 ( R^T sum (p_i - p) x f_i  -  w x I w )

The expression is symbolic (CasADi) so the NLP differentiates it exactly;
:func:`srb_function` wraps it for numeric evaluation, :func:`srb_step_sym` is the NLP's
discrete step.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from jumpcli.constants import GRAVITY_WORLD_MPS2, N_FEET
from jumpcli.plan.euler import rates_from_body_omega_sym, rotation_sym

STATE_DIM: int = 12


def srb_dynamics_sym(x: ca.SX, feet_world: ca.SX, forces_world: ca.SX, mass_kg: float,
                     inertia_body: np.ndarray, seq: str) -> ca.SX:
    """x' (12,) of the SRB; ``feet_world`` and ``forces_world`` are (12,) stacked per foot."""
    p, theta, v, w = x[0:3], x[3:6], x[6:9], x[9:12]
    R = rotation_sym(theta, seq)
    I = ca.DM(np.asarray(inertia_body, dtype=float))
    I_inv = ca.DM(np.linalg.inv(np.asarray(inertia_body, dtype=float)))
    f_sum = ca.SX.zeros(3)
    tau_world = ca.SX.zeros(3)
    for i in range(N_FEET):
        f_i = forces_world[3 * i: 3 * i + 3]
        r_i = feet_world[3 * i: 3 * i + 3] - p
        f_sum += f_i
        tau_world += ca.cross(r_i, f_i)
    p_dot = v
    theta_dot = rates_from_body_omega_sym(theta, w, seq)
    v_dot = f_sum / mass_kg + ca.DM(GRAVITY_WORLD_MPS2)
    w_dot = I_inv @ (R.T @ tau_world - ca.cross(w, I @ w))
    return ca.vertcat(p_dot, theta_dot, v_dot, w_dot)


def srb_step_sym(x: ca.SX, feet_world: ca.SX, forces_world: ca.SX, mass_kg: float, inertia_body: np.ndarray,
                 seq: str, dt_s: float) -> ca.SX:
    """The state one interval of ``dt_s`` later (12,), the forces held over it (the NLP's transcription).

    The COM moves exactly as under a constant force, ``p + dt v + dt^2/2 v'`` with
    ``v + dt v'`` (the interval's force is constant, so this is the true motion of the COM);
    the attitude and the angular velocity take forward-Euler steps.
    """
    xdot = srb_dynamics_sym(x, feet_world, forces_world, mass_kg, inertia_body, seq)
    nxt = x + dt_s * xdot
    return ca.vertcat(nxt[0:3] + 0.5 * dt_s * dt_s * xdot[6:9], nxt[3:STATE_DIM])


def srb_function(mass_kg: float, inertia_body: np.ndarray, seq: str) -> ca.Function:
    """CasADi function ``(x (12,), feet (12,), forces (12,)) -> x' (12,)``."""
    x = ca.SX.sym("x", STATE_DIM)
    feet = ca.SX.sym("feet", 3 * N_FEET)
    forces = ca.SX.sym("forces", 3 * N_FEET)
    return ca.Function("srb", [x, feet, forces], [srb_dynamics_sym(x, feet, forces, mass_kg, inertia_body, seq)],
                       ["x", "feet", "forces"], ["xdot"])


@lru_cache(maxsize=8)
def rotation_function(seq: str) -> ca.Function:
    """CasADi function ``Theta (3,) -> R (3, 3)`` body-to-world (built once per sequence and process)."""
    th = ca.SX.sym("theta", 3)
    return ca.Function("R", [th], [rotation_sym(th, seq)])


@lru_cache(maxsize=32)
def _rotation_map(seq: str, n: int) -> ca.Function:
    return rotation_function(seq).map(n)


def rotation_matrices(seq: str, theta: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body-to-world rotations of the Euler angles ``theta`` (N, 3), rad, in ``seq``:
    :func:`rotation_function` evaluated on every row in one call (the same numbers row by row)."""
    theta = np.asarray(theta, dtype=float).reshape(-1, 3)
    n = theta.shape[0]
    return np.asarray(_rotation_map(seq, n)(theta.T)).reshape(3, n, 3).transpose(1, 0, 2)
