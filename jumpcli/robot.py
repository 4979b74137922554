"""The robot as the planner and controllers see it: lumped SRB properties and leg geometry.

Every number here is computed from the project's MJCF (``jumpcli/model/mini_cheetah.xml``)
at its ``stand`` keyframe by :func:`jumpcli.simulator.robot_params_from_mjcf`; none is
typed twice. Body frame: x forward, y left, z up, origin at the whole robot's COM
at the stand pose. Per-leg arrays follow :data:`jumpcli.constants.FEET`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True, eq=False)
class RobotParams:
    """Lumped single-rigid-body model of the Mini Cheetah and its leg geometry.

    Attributes:
        mass_kg: total mass, trunk + legs + rotors.
        inertia_body_kgm2: (3, 3) whole-robot inertia about its COM at the stand pose, body frame.
        com_in_trunk_m: (3,) whole-robot COM at stand, in the trunk body's frame (trunk origin).
        hip_pos_body_m: (4, 3) hip (thigh-joint) positions at zero abad, relative to the COM, body frame.
        foot_pos_stand_body_m: (4, 3) foot-contact points at stand, relative to the COM, body frame.
        com_height_stand_m: COM height above flat ground at the stand keyframe, feet touching.
        leg_reach_max_m: (4,) planner bound on |foot - hip|, from link lengths and the knee limit.
        foot_radius_m: radius of the sphere feet.
        torque_limit_nm: (3,) abad, hip, knee motor limits.
        stand_joint_pos_rad: (12,) stand keyframe joint angles, leg-major (abad, hip, knee per leg).
    """

    mass_kg: float
    inertia_body_kgm2: np.ndarray
    com_in_trunk_m: np.ndarray
    hip_pos_body_m: np.ndarray
    foot_pos_stand_body_m: np.ndarray
    com_height_stand_m: float
    leg_reach_max_m: np.ndarray
    foot_radius_m: float
    torque_limit_nm: np.ndarray
    stand_joint_pos_rad: np.ndarray

    def __post_init__(self) -> None:
        for name in ("inertia_body_kgm2", "com_in_trunk_m", "hip_pos_body_m", "foot_pos_stand_body_m",
                     "leg_reach_max_m", "torque_limit_nm", "stand_joint_pos_rad"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.inertia_body_kgm2.shape != (3, 3) or self.hip_pos_body_m.shape != (4, 3):
            raise ValueError("RobotParams: inertia must be (3, 3) and hip positions (4, 3)")
        if not self.mass_kg > 0:
            raise ValueError("RobotParams: mass must be positive")

    @property
    def weight_n(self) -> float:
        from jumpcli.constants import GRAVITY_MPS2

        return self.mass_kg * GRAVITY_MPS2


@lru_cache(maxsize=1)
def mini_cheetah() -> RobotParams:
    """The bundled Mini Cheetah's parameters, computed once per process from the MJCF."""
    from jumpcli.simulator import robot_params_from_mjcf

    return robot_params_from_mjcf()
