"""The flight levels its landing legs for the predicted touchdown tilt only as far as a quarter turn's prediction
carries (:func:`jumpcli.control.flight.level_fraction`): levelled all the way, a multi-turn flight's prediction
error fed itself (legs swung against an over-rotation turn the trunk further) and a 720 deg barrel roll landed on
its back."""

from __future__ import annotations

import math

import numpy as np

from jumpcli.control.flight import level_fraction
from jumpcli.control.tuning import TrackTuning
from jumpcli.pipeline import track_options
from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.planner import plan_motion
from jumpcli.run.track import run_track


def test_the_legs_level_fully_within_the_last_quarter_turn() -> None:
    tuning = TrackTuning()
    # No turn, or a quarter turn left: the whole levelling (None), as in every jump that does not turn.
    assert level_fraction(np.zeros(3), 0.4, tuning) is None
    assert level_fraction(np.array([0.0, 0.0, 0.5 * math.pi]), 1.0, tuning) is None
    # Further ahead: the tilt taken out answers a quarter turn's worth of the turn left.
    for turn_left in (2.0, math.pi, 4.0 * math.pi):
        w = np.array([turn_left / 0.5, 0.0, 0.0])
        level = level_fraction(w, 0.5, tuning)
        assert level is not None and 0.0 < level < 1.0
        assert math.isclose(level * turn_left, tuning.flight_level_fraction * tuning.flight_level_turn_rad)


def test_a_720_degree_barrel_roll_lands_upright() -> None:
    # Written as a user would, only its defining keys: planned, it used to land on its back (exit 8).
    spec = motion_from_text("name: roll720\nlanding: {target: [0.3, 0.0]}\nrotation: {axis: roll, angle_deg: 720}\n")
    rollout = run_track(plan_motion(spec), track_options("vboc"))
    m = rollout.metrics
    assert m.success, m.failures
    assert m.landing_error_horizontal_m < 0.05
