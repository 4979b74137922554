"""The Rerun recording reads back with rerun's own reader, holds what it should, and is written atomically."""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
try:
    from rerun.chunk import RrdReader
except ImportError:           # rerun-sdk 0.32, the oldest supported, keeps it in rerun.experimental
    from rerun.experimental import RrdReader

from jumpcli.report import recording
from jumpcli.report.comparison import QUANTITIES, takeoff_comparison, tracked_plan
from jumpcli.robots.description import resolve_robot

from jumpcli.errors import InputError
from jumpcli.report.recording import PHASES, plot_quantities, write_recording
from jumpcli.run.rollout import PHASES as ROLLOUT_PHASES
from jumpcli.run.rollout import Rollout
from jumpcli.sim.geometry import robot_geoms
from jumpcli.run.track import TrackOptions, run_track

# The bundled motions' robot, the Mini Cheetah: its legs and joints name the plots.
FEET, JOINT_NAMES = resolve_robot("mini_cheetah").leg_names, resolve_robot("mini_cheetah").joint_names
PLOT_QUANTITIES = plot_quantities(FEET)


class Readback:
    """An ``.rrd`` read back through ``rerun.chunk.RrdReader``: rows per entity, static apart."""

    def __init__(self, path: Path) -> None:
        reader = RrdReader(path)
        self.recordings = reader.recordings()
        self.blueprints = reader.blueprints()
        self.static: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        self.temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        for chunk in reader.stream():
            side = self.static if chunk.is_static else self.temporal
            side[chunk.entity_path.lstrip("/")].append(chunk.to_record_batch())

    @property
    def entities(self) -> set[str]:
        return set(self.static) | set(self.temporal)

    def times_s(self, entity: str, timeline: str = "sim_time") -> np.ndarray:
        """The ``timeline`` time of every row of ``entity``, s, in time order."""
        t = np.concatenate([b.column(timeline).cast(pa.int64()).to_numpy() for b in self.temporal[entity]])
        return np.sort(t) * 1e-9

    def column(self, entity: str, component: str, *, static: bool = False) -> list:
        """``component`` of every row of ``entity`` (time-ordered), as Python lists."""
        batches = (self.static if static else self.temporal)[entity]
        rows: list[tuple[int, object]] = []
        for b in batches:
            values = b.column(component).to_pylist()
            t = b.column("sim_time").cast(pa.int64()).to_pylist() if not static else [0] * len(values)
            rows.extend(zip(t, values))
        rows.sort(key=lambda r: r[0])
        return [v for _, v in rows]


@pytest.fixture(scope="module")
def spin_rollouts(bundled_plans) -> list[Rollout]:
    """Real rollouts of the spin, both controllers (about a quarter second each)."""
    plan = bundled_plans["spin180"]
    return [run_track(plan, TrackOptions(controller=c)) for c in ("vboc", "open-loop")]


def test_plan_only_reads_back_over_the_plan_time_range(tmp_path, bundled_plans):
    """A plan alone: every reference plot has M + 1 rows spanning t_s[0]..t_s[-1] with the plan's values."""
    plan = bundled_plans["spin180"]
    tr = plan.tracking
    path = write_recording(tmp_path / "spin.rrd", plan)
    rb = Readback(path)
    assert len(rb.recordings) == 1 and rb.recordings[0].application_id == "jumpcli"
    assert len(rb.blueprints) == 1
    for q in PLOT_QUANTITIES:
        if q == "rot_err_deg":
            continue
        t = rb.times_s(f"plots/{q}/reference")
        assert len(t) == len(tr.t_s), q
        np.testing.assert_allclose(t[[0, -1]], tr.t_s[[0, -1]], atol=1e-9)
    com_z = [v[0] for v in rb.column("plots/com_pos_m/z/reference", "Scalars:scalars")]
    np.testing.assert_allclose(com_z, tr.com_pos_m[:, 2], atol=1e-12)
    fz = [v[0] for v in rb.column("plots/force_n/HL/z/reference", "Scalars:scalars")]
    np.testing.assert_allclose(fz, tr.forces_n[:, FEET.index("HL"), 2], atol=1e-9)
    assert "plots/rot_err_deg/reference" not in rb.entities
    assert not any(e.startswith("world/reference/robot") for e in rb.entities)
    assert {"world/terrain/ground", "world/target", "world/reference/com_path", "world/reference/flight_path",
            "world/reference/touchdown", "world/reference/body", "world/reference/body/trunk",
            "world/reference/feet", "world/reference/forces/planned", "phase/reference", "events"} <= rb.entities
    strip = rb.column("world/reference/com_path", "LineStrips3D:strips", static=True)[0][0]
    np.testing.assert_allclose(strip, tr.com_pos_m, atol=1e-6)
    target = rb.column("world/target", "Points3D:positions", static=True)[0][0]
    np.testing.assert_allclose(target, plan.reference.target_com_world_m, atol=1e-6)
    arrows = rb.column("world/reference/forces/planned", "Arrows3D:vectors")
    assert len(arrows) == len(tr.t_s) and all(len(a) == len(FEET) for a in arrows)
    np.testing.assert_allclose(arrows[0], tr.forces_n[0] * recording.FORCE_ARROW_M_PER_N, rtol=1e-6, atol=1e-7)
    states = [s[0] for s in rb.column("phase/reference", "StateChange:state")]
    assert states == ["takeoff", "flight", "landing"]
    np.testing.assert_allclose(rb.times_s("phase/reference"),
                               [0.0, plan.prediction.liftoff_time_s, plan.prediction.touchdown_time_s], atol=1e-9)


@pytest.mark.parametrize("motion", ["gap_jump", "platform_jump"])
def test_terrain_is_drawn(tmp_path, bundled_plans, motion):
    """Terrain boxes are drawn at their corners and the ground slabs leave every gap open."""
    plan = bundled_plans[motion]
    rb = Readback(write_recording(tmp_path / f"{motion}.rrd", plan))
    centers = np.array(rb.column("world/terrain/ground", "Boxes3D:centers", static=True)[0])
    halves = np.array(rb.column("world/terrain/ground", "Boxes3D:half_sizes", static=True)[0])
    lo, hi = centers - halves, centers + halves
    np.testing.assert_allclose(hi[:, 2], 0.0, atol=1e-6)
    for gap in plan.spec.terrain.gaps:
        assert np.all((hi[:, 0] <= gap.x_min_m + 1e-6) | (lo[:, 0] >= gap.x_max_m - 1e-6))
    assert len(centers) == len(plan.spec.terrain.gaps) + 1
    boxes = plan.spec.terrain.boxes
    if boxes:
        c = np.array(rb.column("world/terrain/boxes", "Boxes3D:centers", static=True)[0])
        h = np.array(rb.column("world/terrain/boxes", "Boxes3D:half_sizes", static=True)[0])
        np.testing.assert_allclose(c - h, [b.min_m for b in boxes], atol=1e-6)
        np.testing.assert_allclose(c + h, [b.max_m for b in boxes], atol=1e-6)
    else:
        assert "world/terrain/boxes" not in rb.entities


def test_rollouts_read_back_beside_the_plan(tmp_path, bundled_plans, spin_rollouts):
    """Each rollout has its plots, robot, forces, phases and touchdown over its own ticks, on the plan's clock."""
    plan = bundled_plans["spin180"]
    path = write_recording(tmp_path / "spin_track.rrd", plan, spin_rollouts)
    rb = Readback(path)
    geoms = robot_geoms()
    bodies = list(dict.fromkeys(g.body for g in geoms))
    for src, r in zip(("vboc", "open_loop"), spin_rollouts):
        t = r.t_takeoff_s
        for q in PLOT_QUANTITIES:
            if q != "rot_err_deg":
                assert len(rb.times_s(f"plots/{q}/{src}")) == r.n_ticks, (src, q)
        np.testing.assert_allclose(rb.times_s(f"plots/com_pos_m/z/{src}")[[0, -1]], t[[0, -1]], atol=1e-9)
        assert t[0] < 0.0 < t[-1]
        com_z = [v[0] for v in rb.column(f"plots/com_pos_m/z/{src}", "Scalars:scalars")]
        np.testing.assert_allclose(com_z, r.com_pos_m[:, 2], atol=1e-12)
        err = np.array([v[0] for v in rb.column(f"plots/rot_err_deg/{src}", "Scalars:scalars")])
        finite = r.orientation_error_deg[np.isfinite(r.orientation_error_deg)]
        np.testing.assert_allclose(err, finite, atol=1e-12)
        # The robot: every geom static under its body, every body posed at every tick.
        for g in geoms:
            assert f"world/{src}/robot/{g.body}/{g.name}" in rb.static
        for body in bodies:
            assert len(rb.times_s(f"world/{src}/robot/{body}")) == r.n_ticks
        trunk = np.array([v[0] for v in rb.column(f"world/{src}/robot/trunk", "Transform3D:translation")])
        np.testing.assert_allclose(trunk, r.qpos[:, :3], atol=1e-6)
        quat = np.array([v[0] for v in rb.column(f"world/{src}/robot/trunk", "Transform3D:quaternion")])
        np.testing.assert_allclose(quat, r.qpos[:, [4, 5, 6, 3]], atol=1e-6)    # Rerun's x, y, z, w
        applied = rb.column(f"world/{src}/forces/applied", "Arrows3D:vectors")
        assert len(applied) == r.n_ticks
        k = r.takeoff_start + 10
        np.testing.assert_allclose(applied[k], r.forces_measured_n[k] * recording.FORCE_ARROW_M_PER_N,
                                   rtol=1e-6, atol=1e-7)
        assert f"world/{src}/forces/commanded" in rb.temporal
        states = [s[0] for s in rb.column(f"phase/{src}", "StateChange:state")]
        assert states == ["stand", "takeoff", "flight", "landing"]
        assert rb.times_s(f"phase/{src}")[1] == pytest.approx(0.0, abs=1e-9)
        td = rb.column(f"world/{src}/touchdown", "Points3D:positions", static=True)[0][0]
        np.testing.assert_allclose(td, r.metrics.touchdown_com_m, atol=1e-6)
    assert len(rb.times_s("plots/com_pos_m/z/reference")) == len(plan.tracking.t_s)
    # Marks on the plan's clock: takeoff start at 0, the measured liftoff and touchdown; no trigger.
    for src, r in zip(("vboc", "open_loop"), spin_rollouts):
        assert f"marks/{src}/trigger" not in rb.entities
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/takeoff_start"), [0.0], atol=1e-9)
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/liftoff"), [r.metrics.liftoff_time_s], atol=1e-9)
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/touchdown"), [r.metrics.touchdown_time_s], atol=1e-9)
    assert len(rb.column("events", "TextLog:text")) == 3 + 2 * (4 + 3)
    assert not any(e.startswith("fig6/") for e in rb.entities)


@pytest.fixture(scope="module")
def spin_recording(bundled_plans, spin_rollouts, tmp_path_factory) -> Readback:
    """The spin's plan and both rollouts, written once and read back."""
    path = tmp_path_factory.mktemp("spin") / "spin.rrd"
    return Readback(write_recording(path, bundled_plans["spin180"], spin_rollouts))


def _views(rb_path: Path) -> dict[str, tuple[str, str, list[str]]]:
    """The recording's blueprint read back: view name -> (view class, origin, its contents query)."""
    reader = RrdReader(rb_path)
    views: dict[str, tuple[str, str]] = {}
    queries: dict[str, list[str]] = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        b, path = chunk.to_record_batch(), chunk.entity_path
        if "ViewBlueprint:class_identifier" in b.schema.names:
            views[path] = (b.column("ViewBlueprint:class_identifier").to_pylist()[-1][0],
                           b.column("ViewBlueprint:display_name").to_pylist()[-1][0],
                           b.column("ViewBlueprint:space_origin").to_pylist()[-1][0])
        if "ViewContents:query" in b.schema.names:
            queries[path.rsplit("/", 1)[0]] = b.column("ViewContents:query").to_pylist()[-1]
    return {name: (cls, origin, queries.get(path, [])) for path, (cls, name, origin) in views.items()}


def test_each_rollout_has_its_own_3d_view(tmp_path, bundled_plans, spin_rollouts):
    """Two controllers' robots are not drawn over each other: one 3D view each, showing the world but the
    other's entities; a plan alone has one 3D view of everything."""
    path = write_recording(tmp_path / "two.rrd", bundled_plans["spin180"], spin_rollouts)
    spaces = {name: v for name, v in _views(path).items() if v[0] == "3D"}
    assert spaces == {"3D vboc": ("3D", "world", ["+ $origin/**", "- /world/open_loop/**"]),
                      "3D open_loop": ("3D", "world", ["+ $origin/**", "- /world/vboc/**"])}
    path = write_recording(tmp_path / "plan.rrd", bundled_plans["spin180"])
    assert {name: v for name, v in _views(path).items() if v[0] == "3D"} == {"3D": ("3D", "world", ["$origin/**"])}


def test_joint_angles_velocities_and_torques_with_the_models_limits(spin_recording, spin_rollouts):
    """Every joint's angle, velocity and applied torque is plotted per tick; beside the angle and the torque,
    the limits the scene's MJCF states (read here with MuJoCo itself)."""
    import mujoco

    rb = spin_recording
    for src, r in zip(("vboc", "open_loop"), spin_rollouts):
        model = mujoco.MjModel.from_xml_string(r.scene_mjcf)
        for j, name in enumerate(JOINT_NAMES):
            joint = model.joint(name)
            angle = [v[0] for v in rb.column(f"plots/joint_pos_rad/{name}/{src}", "Scalars:scalars")]
            np.testing.assert_array_equal(angle, r.qpos[:, joint.qposadr[0]])
            speed = [v[0] for v in rb.column(f"plots/joint_vel_radps/{name}/{src}", "Scalars:scalars")]
            np.testing.assert_array_equal(speed, r.qvel[:, joint.dofadr[0]])
            torque = [v[0] for v in rb.column(f"plots/torque_nm/{name}/{src}", "Scalars:scalars")]
            np.testing.assert_array_equal(torque, r.tau_applied_nm[:, j])
    model = mujoco.MjModel.from_xml_string(spin_rollouts[0].scene_mjcf)
    t_all = np.concatenate([r.t_takeoff_s for r in spin_rollouts])
    for name in JOINT_NAMES:
        angle_limits = rb.column(f"plots/joint_pos_rad/{name}/limits", "Scalars:scalars")
        np.testing.assert_array_equal(angle_limits, [model.joint(name).range] * 2)
        torque_limits = rb.column(f"plots/torque_nm/{name}/limits", "Scalars:scalars")
        np.testing.assert_array_equal(torque_limits, [model.actuator(name).ctrlrange] * 2)
        np.testing.assert_allclose(rb.times_s(f"plots/torque_nm/{name}/limits"), [t_all.min(), t_all.max()], atol=1e-9)
    np.testing.assert_array_equal(rb.column("plots/joint_pos_rad/FR_knee/limits", "Scalars:scalars")[0], [0.3, 2.7])
    assert not any(e.startswith("plots/joint_") and e.endswith("/reference") for e in rb.entities)


def _lane(rb: Readback, entity: str) -> tuple[np.ndarray, list[str]]:
    return rb.times_s(entity), [s[0] for s in rb.column(entity, "StateChange:state")]


def test_contact_lanes_per_foot_and_the_qp_outcome(spin_recording, spin_rollouts, bundled_plans):
    """A lane per foot (the rollout's measured contact, the plan's planned one up to its predicted touchdown),
    one for the legs, and the QP outcome over VBOC's takeoff ticks; the tick time and QP iterations plotted."""
    rb, plan = spin_recording, bundled_plans["spin180"]
    for src, r in zip(("vboc", "open_loop"), spin_rollouts):
        for k, foot in enumerate(FEET):
            change = np.flatnonzero(np.r_[True, r.foot_contact[1:, k] != r.foot_contact[:-1, k]])
            t, states = _lane(rb, f"contact/{src}/{foot}")
            np.testing.assert_allclose(t, r.t_takeoff_s[change], atol=1e-9)
            assert states == ["down" if c else "up" for c in r.foot_contact[change, k]]
            assert "up" in states and states[0] == "down"
        t, states = _lane(rb, f"contact/{src}/legs")
        assert states[0] == ("touching" if r.body_contact[0] else "clear")
        ticked = np.isfinite(r.tick_time_us)
        np.testing.assert_array_equal([v[0] for v in rb.column(f"plots/tick_time_us/{src}", "Scalars:scalars")],
                                      r.tick_time_us[ticked])
    # VBOC solves a QP every takeoff tick; open loop has none to show.
    vboc = spin_rollouts[0]
    ticked = np.isfinite(vboc.tick_time_us)
    t, states = _lane(rb, "qp/vboc")
    first, last = np.flatnonzero(ticked)[[0, -1]]
    assert states[0] == ("failed" if vboc.qp_failed[first] else "solved") and states[-1] == "off"
    assert t[0] == pytest.approx(vboc.t_takeoff_s[first]) and t[-1] == pytest.approx(vboc.t_takeoff_s[last + 1])
    assert states.count("failed") == len(np.flatnonzero(np.diff(np.r_[0, vboc.qp_failed[ticked].astype(int)]) == 1))
    iterations = [v[0] for v in rb.column("plots/qp_iterations/vboc", "Scalars:scalars")]
    np.testing.assert_array_equal(iterations, vboc.qp_iterations[ticked])
    assert min(iterations) >= 1
    assert "qp/open_loop" not in rb.entities and "plots/qp_iterations/open_loop" not in rb.entities
    # The plan: its planned stance, every foot up at the planned liftoff, down at the predicted touchdown.
    pr = plan.prediction
    t, states = _lane(rb, "contact/reference/FR")
    assert states == ["down", "up", "down"]
    np.testing.assert_allclose(t, [0.0, pr.liftoff_time_s, pr.touchdown_time_s], atol=1e-9)


def test_units_are_in_the_plot_names(spin_recording):
    """Every plotted quantity names its unit (m, m/s, rad/s, deg, N, rad, N m, us) or is a count."""
    quantities = {e.split("/")[1] for e in spin_recording.entities if e.startswith("plots/")}
    assert quantities == {"com_pos_m", "com_vel_mps", "omega_body_radps", "euler_deg", "rot_err_deg", "force_n",
                          "joint_pos_rad", "joint_vel_radps", "torque_nm", "tick_time_us", "qp_iterations"}


def test_payload_is_drawn_from_the_rollouts_own_scene(tmp_path, bundled_plans, spin_rollouts):
    """A rollout with a payload shows its box on the trunk (from the rollout's scene MJCF, read here with
    MuJoCo itself), posed with the trunk, the trunk see-through; the nominal rollout has none."""
    import mujoco

    plan = bundled_plans["spin180"]
    loaded = run_track(plan, TrackOptions(controller="open-loop", payload_kg=3.0))
    rb = Readback(write_recording(tmp_path / "payload.rrd", plan, [loaded, spin_rollouts[0]]))
    model = mujoco.MjModel.from_xml_string(loaded.scene_mjcf)
    box = model.geom("payload")
    half = rb.column("world/open_loop/robot/payload/payload", "Boxes3D:half_sizes", static=True)[0][0]
    np.testing.assert_allclose(half, box.size, atol=1e-6)
    pose = np.array([v[0] for v in rb.column("world/open_loop/robot/payload", "Transform3D:translation")])
    np.testing.assert_allclose(pose, loaded.qpos[:, :3], atol=1e-6)          # welded at the trunk's origin
    assert model.body("payload").mass[0] == pytest.approx(3.0)
    fill = rb.column("world/open_loop/robot/trunk/trunk", "Boxes3D:fill_mode", static=True)[0]
    assert fill != rb.column("world/vboc/robot/trunk/trunk", "Boxes3D:fill_mode", static=True)[0]
    assert not any(e.startswith("world/vboc/robot/payload") for e in rb.entities)


def test_duplicate_controllers_get_their_own_entities(tmp_path, bundled_plans, spin_rollouts):
    """Two rollouts of the same controller are drawn side by side, not on top of each other's rows."""
    vboc = spin_rollouts[0]
    rb = Readback(write_recording(tmp_path / "twice.rrd", bundled_plans["spin180"], [vboc, vboc]))
    assert len(rb.times_s("plots/com_pos_m/z/vboc")) == vboc.n_ticks
    assert len(rb.times_s("plots/com_pos_m/z/vboc_2")) == vboc.n_ticks


def test_error_while_writing_leaves_no_partial_file(tmp_path, bundled_plans, spin_rollouts, monkeypatch):
    """An error in the middle of logging keeps the old file as it was and leaves no temporary file."""
    path = tmp_path / "run.rrd"
    path.write_bytes(b"previous recording")
    calls = {"n": 0}
    real = recording._log_track

    def fail_on_second_track(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(recording, "_log_track", fail_on_second_track)
    with pytest.raises(RuntimeError, match="disk full"):
        write_recording(path, bundled_plans["spin180"], spin_rollouts)
    assert calls["n"] == 2
    assert path.read_bytes() == b"previous recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_bad_input_writes_nothing(tmp_path, bundled_plans, spin_rollouts):
    """A wrong suffix, a malformed viewer URL or an undrawable rollout fail with InputError and write nothing."""
    plan = bundled_plans["spin180"]
    with pytest.raises(InputError, match=r"\.rrd"):
        write_recording(tmp_path / "run.npz", plan)
    with pytest.raises(InputError, match="gRPC URL"):
        write_recording(tmp_path / "run.rrd", plan, connect="localhost:9876")
    bad = dataclasses.replace(spin_rollouts[0], phase=np.full(spin_rollouts[0].n_ticks, 9, dtype=np.int8))
    with pytest.raises(InputError, match="phase code 9"):
        write_recording(tmp_path / "run.rrd", plan, [bad])
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- running jumps


@pytest.fixture(scope="module")
def running(trot_gap_runs, bundled_plans, tmp_path_factory) -> tuple[Readback, list[Rollout]]:
    """trot_gap's recording (the nominal plan file's plan, VBOC and open loop), read back."""
    rollouts = [trot_gap_runs[c].rollout for c in ("vboc", "open-loop")]
    path = write_recording(tmp_path_factory.mktemp("running") / "trot_gap.rrd", bundled_plans["trot_gap"], rollouts)
    return Readback(path), rollouts


def test_running_jump_is_on_the_simulation_time(running):
    """Run-up and jump on one time line, sim_time = Rollout.t_s; takeoff_time counts from each takeoff start."""
    rb, rollouts = running
    for src, r in zip(("vboc", "open_loop"), rollouts):
        t0 = float(r.t_s[r.takeoff_start])
        t = rb.times_s(f"plots/com_pos_m/z/{src}")
        np.testing.assert_allclose(t, r.t_s, atol=1e-9)
        np.testing.assert_allclose(rb.times_s(f"plots/com_pos_m/z/{src}", "takeoff_time"), r.t_s - t0, atol=1e-9)
        com_z = [v[0] for v in rb.column(f"plots/com_pos_m/z/{src}", "Scalars:scalars")]
        np.testing.assert_allclose(com_z, r.com_pos_m[:, 2], atol=1e-12)
        assert len(rb.times_s(f"world/{src}/robot/trunk")) == r.n_ticks
    # The reference is the plan the run tracked, drawn from the takeoff start.
    r = rollouts[0]
    plan = tracked_plan(r)
    t0 = float(r.t_s[r.takeoff_start])
    np.testing.assert_allclose(rb.times_s("plots/com_pos_m/x/reference"), plan.tracking.t_s + t0, atol=1e-9)
    com_x = [v[0] for v in rb.column("plots/com_pos_m/x/reference", "Scalars:scalars")]
    np.testing.assert_allclose(com_x, plan.tracking.com_pos_m[:, 0], atol=1e-12)
    np.testing.assert_allclose(rb.times_s("phase/reference"),
                               t0 + np.array([0.0, plan.prediction.liftoff_time_s, plan.prediction.touchdown_time_s]),
                               atol=1e-9)


def test_running_jump_phases_and_marks(running):
    """Every phase (run-up and gait styled too) as a state; the trigger, takeoff start, liftoff and touchdown marked."""
    rb, rollouts = running
    config = rb.column("phase/vboc", "StateConfiguration:values", static=True)[0]
    assert list(config) == list(PHASES) and {"run-up", "gait"} <= set(config)
    for src, r in zip(("vboc", "open_loop"), rollouts):
        change = np.flatnonzero(np.r_[True, r.phase[1:] != r.phase[:-1]])
        expected = [{"settle": "stand"}.get(ROLLOUT_PHASES[int(c)], ROLLOUT_PHASES[int(c)]) for c in r.phase[change]]
        assert [s[0] for s in rb.column(f"phase/{src}", "StateChange:state")] == expected
        assert expected[:3] == ["stand", "run-up", "takeoff"]
        np.testing.assert_allclose(rb.times_s(f"phase/{src}"), r.t_s[change], atol=1e-9)
        run, m = r.run, r.metrics
        t0 = float(r.t_s[r.takeoff_start])
        assert t0 == pytest.approx(run["takeoff_start_time_s"], abs=0.5 * r.ctrl_dt_s)
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/trigger"), [run["trigger_time_s"]], atol=1e-9)
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/takeoff_start"), [t0], atol=1e-9)
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/takeoff_start", "takeoff_time"), [0.0], atol=1e-9)
        np.testing.assert_allclose(rb.times_s(f"marks/{src}/liftoff"), [t0 + m.liftoff_time_s], atol=1e-9)
        if m.touchdown_time_s is not None:
            np.testing.assert_allclose(rb.times_s(f"marks/{src}/touchdown"), [t0 + m.touchdown_time_s], atol=1e-9)
        text = rb.column(f"marks/{src}/trigger", "TextLog:text")[0][0]
        assert "trigger" in text and run["jump"] in text
        labels = rb.column(f"world/{src}/marks", "Points3D:labels", static=True)[0]
        assert labels[:3] == ["trigger", "takeoff_start", "liftoff"]
        points = rb.column(f"world/{src}/marks", "Points3D:positions", static=True)[0]
        np.testing.assert_allclose(points[0], run["trigger_com_m"], atol=1e-6)
    assert rb.times_s("marks/vboc/trigger")[0] < rb.times_s("marks/vboc/takeoff_start")[0]


def test_running_jump_fig6_series_match_the_runs(running):
    """fig6/<quantity>/<series>: the reference, the knots and both rollouts over 0..1 s from the takeoff start."""
    rb, rollouts = running
    comparison = takeoff_comparison(rollouts)
    for s in comparison.series:
        for q in QUANTITIES:
            path = f"fig6/{q}/{s.source}"
            np.testing.assert_allclose(rb.times_s(path, "takeoff_time"), s.t_s, atol=1e-9)
            np.testing.assert_allclose(rb.times_s(path), s.takeoff_start_sim_s + s.t_s, atol=1e-9)
            values = [v[0] for v in rb.column(path, "Scalars:scalars")]
            np.testing.assert_allclose(values, s.values[q], atol=1e-12)
    r = rollouts[1]
    sel = (r.t_takeoff_s > -1e-9) & (r.t_takeoff_s < 1.0 + 1e-9)
    vel_z = [v[0] for v in rb.column("fig6/vel_z_mps/open_loop", "Scalars:scalars")]
    np.testing.assert_allclose(vel_z, r.com_vel_mps[sel, 2], atol=1e-12)
    knots = rb.column("fig6/com_z_m/optimization", "Scalars:scalars")
    assert len(knots) == len(comparison.plans["reference"].X)
    assert "SeriesPoints:markers" in rb.static["fig6/com_z_m/optimization"][0].schema.names
    assert len(rb.blueprints) == 1


def test_other_runs_appear_in_fig6_only(tmp_path, trot_gap_runs, bundled_plans):
    """comparison_rollouts (another run folder's open loop) are drawn in the Fig. 6 view, not as a robot."""
    vboc, open_loop = (trot_gap_runs[c].rollout for c in ("vboc", "open-loop"))
    rb = Readback(write_recording(tmp_path / "one.rrd", bundled_plans["trot_gap"], [vboc],
                                  comparison_rollouts=[open_loop]))
    assert "fig6/com_x_m/open_loop" in rb.entities and "fig6/com_x_m/vboc" in rb.entities
    assert not any(e.startswith("world/open_loop") or e.startswith("plots/com_pos_m/x/open_loop") for e in rb.entities)
