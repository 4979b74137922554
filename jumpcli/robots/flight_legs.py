"""Where the legs go in the air: the landing pose's formula and the flight's tuning numbers (plain Python floats).

One owner for what two stages must agree on. The flight (:func:`jumpcli.control.flight.landing_feet_trunk`) puts
the feet where :func:`landing_feet_about_com` says, and the planner (:func:`jumpcli.plan.choices.landing_feet_offsets_m`)
expects them there when it checks that they land on the landing patch; the planner's clearance check
(:func:`jumpcli.plan.choices.flight_clearance_problem`) counts the flight's tuck time :data:`FLIGHT_TUCK_S`. The
controllers' tuning (:class:`jumpcli.control.tuning.TrackTuning`) takes its defaults from here, and the planner reads
them from here too, so plan/ imports nothing of control/.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jumpcli.constants import GRAVITY_MPS2

__all__ = ["FLIGHT_TUCK_S", "LANDING_CAPTURE_GAIN", "LANDING_FRICTION_FRACTION", "landing_feet_about_com"]

# How long the flight PD takes to pull a leg in, s (TrackTuning.flight_tuck_s).
FLIGHT_TUCK_S: float = 0.1
# The landing's capture point is this times v sqrt(h / g) (TrackTuning.landing_capture_gain).
LANDING_CAPTURE_GAIN: float = 1.0
# The landing's friction pyramid is this fraction of mu; the capture step's footprint is shrunk by it
# (TrackTuning.landing_friction_fraction).
LANDING_FRICTION_FRACTION: float = 0.7


def landing_feet_about_com(hips: Sequence[Sequence[float]], stand: Sequence[Sequence[float]], vx: float, vy: float,
                           landing_height_m: float, leg_length_m: float, foot_radius_m: float,
                           capture_gain: float = LANDING_CAPTURE_GAIN,
                           friction_fraction: float = LANDING_FRICTION_FRACTION) -> list[list[float]]:
    """(4, 3) foot sphere centres about the COM at touchdown, in the legs' frame F, m (a list of lists of floats).

    ``hips`` (4, 3) the hips and ``stand`` (4, 2 or more) the stand feet's xy about the COM, and the COM's horizontal
    velocity ``vx``, ``vy`` (m/s), all in F (x, y level, z up). The feet go under the hips (the stand pose's xy) at
    ``landing_height_m`` below the COM, shifted by the capture step: the least shift, per axis of F, that brings the
    capture point ``capture_gain v sqrt(h / g)`` (the linear inverted pendulum's: where a foot stops the COM over
    it) inside the box of the stand feet shrunk by ``friction_fraction`` (a capture point inside the support
    polygon is capturable; the centre of pressure keeps the margin the landing's forces keep inside friction).
    No leg is longer than ``leg_length_m`` (a straight leg meets the ground stiffly): a foot beyond it is brought
    in horizontally to where that leg reaches at the landing height, and raised onto that sphere if still beyond.
    """
    capture_s = capture_gain * math.sqrt(landing_height_m / GRAVITY_MPS2)
    # Per foot in plain floats (the arithmetic numpy's elementwise calls did, foot by foot: the flight's tick).
    step = []
    for c, axis in ((capture_s * vx, 0), (capture_s * vy, 1)):
        along = [f[axis] for f in stand]
        # np.clip's min(max(c, lo), hi)
        step.append(c - min(max(c, friction_fraction * min(along)), friction_fraction * max(along)))
    dx, dy = step
    cap = leg_length_m
    rel = [[f[0] + dx - hx, f[1] + dy - hy, -landing_height_m - hz] for f, (hx, hy, hz) in zip(stand, hips)]
    horiz = np.hypot([r[0] for r in rel], [r[1] for r in rel]).tolist()
    horiz_max = math.sqrt(max(cap * cap - landing_height_m ** 2, 0.0))
    feet = []
    for (rx, ry, rz), h, (hx, hy, hz) in zip(rel, horiz, hips):
        shrink = min(1.0, horiz_max / max(h, 1e-9))
        rx, ry = rx * shrink, ry * shrink
        rz = max(rz, -math.sqrt(max(cap * cap - (rx * rx + ry * ry), 0.0)))
        feet.append([hx + rx, hy + ry, hz + rz + foot_radius_m])
    return feet
