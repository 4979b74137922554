"""Names and fixed numbers shared by every stage, defined once.

Leg order is MIT's (Cheetah-Software): front-right, front-left, hind-right,
hind-left. Every per-foot array in jumpcli is indexed in this order.
"""

from __future__ import annotations

import numpy as np

FEET: tuple[str, ...] = ("FR", "FL", "HR", "HL")
N_FEET: int = len(FEET)

# Body-frame side of each leg: +1 left (y > 0), -1 right. Front/hind: +1 front.
LEG_SIDE_SIGN: tuple[int, ...] = (-1, 1, -1, 1)
LEG_FRONT_SIGN: tuple[int, ...] = (1, 1, -1, -1)

JOINTS_PER_LEG: tuple[str, ...] = ("abad", "hip", "knee")

GRAVITY_WORLD_MPS2: np.ndarray = np.array([0.0, 0.0, -9.81])
GRAVITY_MPS2: float = 9.81

CTRL_RATE_HZ: float = 500.0
CTRL_DT_S: float = 1.0 / CTRL_RATE_HZ

# Actuated joints, leg-major: FR_abad, FR_hip, FR_knee, FL_abad, ... Every (12,) joint array
# in jumpcli (angles, velocities, torques) is ordered like this; MJCF joints and motors use
# these names.
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{joint}" for leg in FEET for joint in JOINTS_PER_LEG)
N_JOINTS: int = len(JOINT_NAMES)
