"""Flight over edges: which legs the flight pulls in.

The legs a flight pulls in are decided from where the robot is now (:func:`jumpcli.control.flight.legs_to_clear_edges`);
the states here are the standing robot carried to hand-picked places over hand-built terrain.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jumpcli.control.flight import legs_to_clear_edges
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan.terrain import Gap, Terrain, TerrainBox
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import MeasuredState, Simulation


@pytest.fixture(scope="module")
def standing() -> tuple[Simulation, MeasuredState, TrackTuning]:
    sim = Simulation()
    return sim, sim.reset_to_stand(), TrackTuning().resolved(robot_params(sim.robot))


def _moved(ms: MeasuredState, dx_m: float, dz_m: float) -> MeasuredState:
    """The standing robot carried by (dx, 0, dz), at rest (no lookahead)."""
    shift = np.array([dx_m, 0.0, dz_m])
    return dataclasses.replace(ms, com_pos_world_m=ms.com_pos_world_m + shift,
                               foot_pos_world_m=ms.foot_pos_world_m + shift)


def _hind(ms: MeasuredState) -> list[int]:
    return [k for k in range(4) if ms.foot_pos_world_m[k, 0] < ms.com_pos_world_m[0]]


def test_no_leg_is_pulled_in_over_the_ground_it_lands_on(standing) -> None:
    """Coming down on flat ground, or on the far side of a gap, every leg stays out for the touchdown."""
    sim, ms, tuning = standing
    robot = robot_params(sim.robot)
    low = _moved(ms, 0.0, 0.005)
    assert legs_to_clear_edges(low, robot, tuning, Terrain(), 0.0) == []
    gap_behind = Terrain(gaps=(Gap("g", -1.0, -0.5),))
    assert legs_to_clear_edges(low, robot, tuning, gap_behind, 0.0) == []


def test_legs_low_over_a_gap_are_pulled_in_and_high_ones_are_not(standing) -> None:
    """Hind feet over a gap below the far side's level are pulled in (they would strike its far wall); the same
    feet 0.1 m higher, and the front feet over the far side, are not."""
    sim, ms, tuning = standing
    robot = robot_params(sim.robot)
    hind = _hind(ms)
    x_hind = float(np.mean(ms.foot_pos_world_m[hind, 0]))
    terrain = Terrain(gaps=(Gap("g", x_hind - 0.2, x_hind + 0.05),))
    assert sorted(legs_to_clear_edges(_moved(ms, 0.0, 0.0), robot, tuning, terrain, 0.0)) == sorted(hind)
    assert legs_to_clear_edges(_moved(ms, 0.0, 0.1), robot, tuning, terrain, 0.0) == []


def test_legs_below_a_platform_they_land_on_are_pulled_in(standing) -> None:
    """Feet level with the floor in front of a 0.2 m platform the jump lands on are pulled in (its face is ahead of
    them); feet over its top are not."""
    sim, ms, tuning = standing
    robot = robot_params(sim.robot)
    x_front = float(np.max(ms.foot_pos_world_m[:, 0]))
    platform = TerrainBox("p", "platform", (x_front + 0.02, -1.0, 0.0), (x_front + 2.0, 1.0, 0.2))
    moving = dataclasses.replace(_moved(ms, 0.0, 0.0), com_vel_world_mps=np.array([1.0, 0.0, 0.0]))
    assert legs_to_clear_edges(moving, robot, tuning, Terrain(boxes=(platform,)), 0.2) == [0, 1, 2, 3]
    on_top = _moved(ms, 0.5, 0.2)
    assert legs_to_clear_edges(on_top, robot, tuning, Terrain(boxes=(platform,)), 0.2) == []


def test_a_leg_over_a_hurdle_is_pulled_in_whatever_its_height(standing) -> None:
    """A foot over ground higher than the landing spot (a hurdle) is pulled in even well above it."""
    sim, ms, tuning = standing
    robot = robot_params(sim.robot)
    front = [k for k in range(4) if k not in _hind(ms)]
    x_front = float(np.mean(ms.foot_pos_world_m[front, 0]))
    hurdle = TerrainBox("h", "hurdle", (x_front - 0.05, -1.0, 0.0), (x_front + 0.05, 1.0, 0.15))
    high = _moved(ms, 0.0, 0.4)
    assert sorted(legs_to_clear_edges(high, robot, tuning, Terrain(boxes=(hurdle,)), 0.0)) == sorted(front)
