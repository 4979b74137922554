"""The state estimate the controllers see under observation noise and delay (docs/method.md section 5, "State estimate").

Two parts, each used only when there is something to correct: :class:`ComEstimator` (noise on the COM)
and :class:`DelayPredictor` (a state seen late).

A Kalman filter on the whole robot's COM position and velocity, fed by the noisy observation
(:func:`jumpcli.run.track.observe`) and, as its process model, by the ground forces the phase
controllers commanded the tick before: ``m a = f + m g`` (the nominal mass; ``f`` the total commanded
ground force on the robot: the takeoff's forces on its stance feet, none in flight, the landing's
balance forces). It is what a real robot's controllers read instead of a raw measurement: a sensor's
per-tick noise averaged over the ticks the force model predicts well.

Why: the takeoff's feedback gains grow toward liftoff (the finite-horizon Riccati's 1 / time left: on
the bundled plans the lateral force per unit of lateral velocity error rises from ~300 N s/m
mid-takeoff to ~3600 N s/m at the last sample). Fed the raw observation, a velocity noise of 0.05 m/s
a tick became lateral force commands of ~100 N per foot in the last 10 ms, which the legs realise
neither in size nor in sign; the roll they leave at liftoff (0.3-1.1 rad/s) grows about 25-fold in a
backflip's flight (its pitch axis is the whole robot's intermediate principal axis of inertia: an
unstable spin) and rolls a platform jump's trunk over as the legs chase the tilt: the robot landed on
its side. The estimate's error is a few times smaller and smooth.

The filter runs per world axis on ``(p, v)`` with the same covariance on each (the noise is
isotropic): predict with the commanded acceleration and a white acceleration error of standard
deviation :attr:`jumpcli.control.tuning.TrackTuning.estimate_accel_std_mps2` (the force model's error),
update with the observed position and velocity at the noise's standard deviations (the sensor model;
``StateNoise``). A tick with no force model (settling, a running jump's gait) restarts the filter at
the observation. Without noise on the COM position and velocity there is nothing to filter: the
channel uses no estimator and the controllers see the observation as before.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from jumpcli.constants import GRAVITY_MPS2
from jumpcli.plan import so3

__all__ = ["ComEstimator", "DelayPredictor"]


class ComEstimator:
    """Kalman filter on the COM's position and velocity (world frame; see the module docstring).

    Args:
        dt_s: the control period, s (one :meth:`update` per tick).
        mass_kg: the nominal mass the force model divides by, kg.
        pos_std_m, vel_std_mps: the observation noise's standard deviations (m, m/s; not both 0).
        accel_std_mps2: the force model's acceleration error, standard deviation, m/s^2 (> 0).
    """

    def __init__(self, dt_s: float, mass_kg: float, pos_std_m: float, vel_std_mps: float,
                 accel_std_mps2: float) -> None:
        if not (pos_std_m > 0.0 or vel_std_mps > 0.0):
            raise ValueError("ComEstimator: no noise to filter (pos_std_m and vel_std_mps are 0)")
        if not accel_std_mps2 > 0.0:
            raise ValueError(f"ComEstimator: accel_std_mps2 must be > 0, got {accel_std_mps2}")
        dt = float(dt_s)
        self.dt_s, self.mass_kg = dt, float(mass_kg)
        self._F = np.array([[1.0, dt], [0.0, 1.0]])
        self._Q = accel_std_mps2 ** 2 * np.array([[dt ** 4 / 4.0, dt ** 3 / 2.0], [dt ** 3 / 2.0, dt ** 2]])
        self._R = np.diag([pos_std_m ** 2, vel_std_mps ** 2])
        self._g = np.array([0.0, 0.0, -GRAVITY_MPS2])
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next :meth:`update` starts at its observation."""
        self._x: np.ndarray | None = None     # (2, 3): position, velocity rows
        self._P = self._R.copy()
        self._force: np.ndarray | None = None

    def command(self, ground_force_world_n: np.ndarray | None) -> None:
        """The total ground force on the robot (3,), world, N, that this tick's torques ask for (the model of
        the interval to the next :meth:`update`); None: no model (the next update restarts the filter)."""
        self._force = None if ground_force_world_n is None else np.asarray(ground_force_world_n, dtype=float)

    def update(self, com_pos_world_m: np.ndarray, com_vel_world_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimate at this tick from its observation ((3,) m and (3,) m/s, world): (position, velocity)."""
        z = np.stack([com_pos_world_m, com_vel_world_mps])
        force, self._force = self._force, None
        if self._x is None or force is None:
            self._x, self._P = z, self._R.copy()
            return z[0].copy(), z[1].copy()
        dt = self.dt_s
        a = force / self.mass_kg + self._g
        x = self._F @ self._x + np.outer([0.5 * dt * dt, dt], a)
        P = self._F @ self._P @ self._F.T + self._Q
        K = P @ np.linalg.inv(P + self._R)
        self._x = x + K @ (z - x)
        self._P = (np.eye(2) - K) @ P
        return self._x[0].copy(), self._x[1].copy()


class DelayPredictor:
    """The state seen ``delay_ticks`` late, carried forward to now through the single rigid body and the forces
    the phases commanded since (a Smith predictor: the controllers know their own latency and their own commands).

    From the delayed state, per tick of the delay with that tick's commanded ground forces ``f_i`` (4, 3) at
    the feet seen then: ``m a = sum f_i + m g``; ``I w' = R^T sum (p_i - c) x f_i - w x I w`` (body frame,
    the nominal mass and inertia); the attitude turned by ``w dt``. The whole robot's attitude and angular
    velocity (the takeoff controller's) are carried so; the trunk's (the flight's and landing's) turn at
    their own rate and change it by the same ``w'``. Until every one of the last ``delay_ticks`` ticks has
    a force model (settling, a running jump's gait) the delayed state is passed on as it is.

    Why: turning fast, the delayed state is behind by ``delay * w'``: a barrel roll's takeoff
    (``w'`` ~ 50 rad/s^2) seen 2 ticks late kept pushing a roll it had already made, left the ground at
    12.9 rad/s for the planned 11.9 and landed on its side; predicted, at 12.3.

    Args:
        delay_ticks: the channel's delay, control ticks (>= 1).
        dt_s: the control period, s.
        mass_kg, inertia_body_kgm2: the nominal single rigid body (kg; (3, 3) kg m^2, body frame).
    """

    def __init__(self, delay_ticks: int, dt_s: float, mass_kg: float, inertia_body_kgm2: np.ndarray) -> None:
        if delay_ticks < 1:
            raise ValueError(f"DelayPredictor: delay_ticks must be >= 1, got {delay_ticks}")
        self.delay_ticks, self.dt_s, self.mass_kg = int(delay_ticks), float(dt_s), float(mass_kg)
        self._I = np.asarray(inertia_body_kgm2, dtype=float)
        self._I_inv = np.linalg.inv(self._I)
        self._g = np.array([0.0, 0.0, -GRAVITY_MPS2])
        self._forces: deque[np.ndarray | None] = deque(maxlen=self.delay_ticks)

    def reset(self) -> None:
        self._forces.clear()

    def command(self, foot_forces_world_n: np.ndarray | None) -> None:
        """This tick's commanded ground forces (4, 3), world, N (None: unknown)."""
        self._forces.append(None if foot_forces_world_n is None else np.array(foot_forces_world_n, dtype=float))

    @property
    def ready(self) -> bool:
        """Whether every tick of the delay has a force model."""
        return len(self._forces) == self.delay_ticks and all(f is not None for f in self._forces)

    def predict(self, com_pos_world_m: np.ndarray, com_vel_world_mps: np.ndarray, R_world_body: np.ndarray,
                omega_body_radps: np.ndarray, R_world_trunk: np.ndarray, omega_trunk_radps: np.ndarray,
                foot_pos_world_m: np.ndarray) -> tuple[np.ndarray, ...]:
        """The delayed state carried to now (call when :attr:`ready`): COM position (3,) and velocity (3,), the whole
        robot's attitude (3, 3) and body angular velocity (3,), the trunk's attitude (3, 3) and rate (3,)."""
        dt, m, I, I_inv, g = self.dt_s, self.mass_kg, self._I, self._I_inv, self._g
        p, v = np.array(com_pos_world_m, dtype=float), np.array(com_vel_world_mps, dtype=float)
        R, w = np.array(R_world_body, dtype=float), np.array(omega_body_radps, dtype=float)
        Rt, wt = np.array(R_world_trunk, dtype=float), np.array(omega_trunk_radps, dtype=float)
        for f in self._forces:
            assert f is not None
            a = f.sum(axis=0) / m + g
            moment = np.cross(foot_pos_world_m - p, f).sum(axis=0)
            dw = dt * (I_inv @ (R.T @ moment - np.cross(w, I @ w)))
            p = p + dt * v + (0.5 * dt * dt) * a
            v = v + dt * a
            R, Rt = R @ so3.exp(w * dt), Rt @ so3.exp(wt * dt)
            w, wt = w + dw, wt + dw
        return p, v, R, w, Rt, wt
