"""The COM state estimate the controllers see under observation noise (docs/method.md section 5, "State estimate").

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

import numpy as np

from jumpcli.constants import GRAVITY_MPS2

__all__ = ["ComEstimator"]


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
