"""Names and fixed numbers shared by every stage, defined once.

jumpcli plans for quadrupeds: four legs of three joints (abduction, hip, knee). Which leg is
which, and their names, come from the robot file (:mod:`jumpcli.robots.description`): every
per-foot array is in its leg order, every (12,) joint array in its joints, leg-major.
"""

from __future__ import annotations

import numpy as np

N_FEET: int = 4
# The joints of a leg, from the trunk outwards (the robot file's keys for them).
JOINTS_PER_LEG: tuple[str, ...] = ("abduction", "hip", "knee")
N_JOINTS: int = N_FEET * len(JOINTS_PER_LEG)

GRAVITY_WORLD_MPS2: np.ndarray = np.array([0.0, 0.0, -9.81])
GRAVITY_MPS2: float = 9.81

CTRL_RATE_HZ: float = 500.0
# What time of a planning computation is charged to the simulated clock (a running jump's trigger, a replan):
# this process's CPU time, the wall time, or none (only a fixed latency).
CHARGE_CLOCKS: tuple[str, ...] = ("cpu", "wall", "none")
CTRL_DT_S: float = 1.0 / CTRL_RATE_HZ

# A jump's success (jumpcli.run.metrics) is judged this long after touchdown, s: upright is the
# trunk's z axis within UPRIGHT_TILT_MAX_DEG (deg) of vertical then. The plan's choices use the tilt too.
SETTLED_AFTER_S: float = 1.0
UPRIGHT_TILT_MAX_DEG: float = 30.0
