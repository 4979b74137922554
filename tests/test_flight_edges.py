"""Flight over edges: which legs the flight pulls in.

The legs a flight pulls in are decided from where the robot is now (:func:`jumpcli.control.flight.legs_to_clear_edges`);
the states here are the standing robot carried to hand-picked places over hand-built terrain.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from jumpcli.control.flight import knees_clear_of_edges, legs_to_clear_edges, predict_touchdown_s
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


@pytest.mark.parametrize("robot_name", [None, "go1"])
def test_the_knees_closed_form_is_mujocos(robot_name) -> None:
    """The knee centres of the closed-form kinematics are the shank bodies' origins MuJoCo's own forward
    kinematics puts there (trunk frame), at random joint angles about the stand."""
    from jumpcli.robots.description import resolve_robot

    sim = Simulation() if robot_name is None else Simulation(robot=resolve_robot(robot_name))
    ms = sim.reset_to_stand()
    m, d = sim.model, sim.data
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = ms.joint_pos_rad + rng.normal(0.0, 0.4, 12)
        d.qpos[np.asarray(sim._ids.joint_qpos_adr)] = q
        mujoco.mj_kinematics(m, d)
        R, p = d.xmat[sim._ids.trunk_body].reshape(3, 3), d.xpos[sim._ids.trunk_body]
        mj = np.array([(d.xpos[b] - p) @ R for b in sim._ids.foot_body])
        assert np.allclose(sim.leg_knees_body(q), mj, atol=1e-12)


def test_a_hind_knee_coming_down_onto_the_edge_it_left_is_stepped_clear(standing) -> None:
    """Coming down 0.1 m above the landing height at 1 m/s forward, 2 m/s down, just past a 0.2 m platform's
    edge: in the stand pose the hind knees (which trail the hind feet) sweep down onto the edge, so the hind
    feet are stepped forward until the knees, followed densely along the rest of the flight, stay clear of it;
    the front legs keep their pose. Over flat ground the pose is left as it is."""
    from jumpcli.constants import GRAVITY_MPS2
    from jumpcli.control.flight import com_in_trunk_now

    sim, ms, tuning = standing
    robot = robot_params(sim.robot)
    q = np.array(sim.stand_joint_pos_rad, dtype=float)
    falling = dataclasses.replace(_moved(ms, 0.0, 0.1), com_vel_world_mps=np.array([1.0, 0.0, -2.0]))
    t_td = predict_touchdown_s(falling, 0.1)
    R = falling.R_world_body
    trunk_rel_com = -R @ com_in_trunk_now(sim, falling, robot)
    hind = _hind(ms)

    def lowest_over_the_platform(pose: np.ndarray, edge: float) -> float:
        """The least height above the platform's top of a hind knee over it, on 200 points of the flight."""
        lowest = np.inf
        for t in np.linspace(0.0, t_td, 200):
            com = falling.com_pos_world_m + falling.com_vel_world_mps * t - [0.0, 0.0, 0.5 * GRAVITY_MPS2 * t * t]
            for x, _, z in (com + trunk_rel_com + sim.leg_knees_body(pose)[hind] @ R.T).tolist():
                if x <= edge:
                    lowest = min(lowest, z - 0.2)
        return lowest

    knees_now = falling.com_pos_world_m + trunk_rel_com + sim.leg_knees_body(q) @ R.T
    edge = float(np.max(knees_now[hind, 0])) + 0.03      # the hind knees 3 cm over the platform now
    platform = TerrainBox("p", "platform", (-2.0, -1.0, 0.0), (edge, 1.0, 0.2))
    margin = 2.0 * robot.foot_radius_m
    assert lowest_over_the_platform(q, edge) < 0.0        # the stand pose's knees would come down inside it
    out = knees_clear_of_edges(sim, falling, np.zeros(3), q, q, 1.0, t_td, robot, Terrain(boxes=(platform,)), 0.0)
    assert lowest_over_the_platform(out, edge) >= margin - 1e-3
    for k in range(4):
        moved = not np.array_equal(out[3 * k:3 * k + 3], q[3 * k:3 * k + 3])
        assert moved == (k in hind)
    assert all(sim.leg_forward_kinematics_body(out)[k, 0] > sim.leg_forward_kinematics_body(q)[k, 0] for k in hind)
    assert np.array_equal(knees_clear_of_edges(sim, falling, np.zeros(3), q, q, 1.0, t_td, robot, Terrain(), 0.0), q)
