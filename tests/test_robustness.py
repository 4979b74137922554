"""The robustness benchmark (issue 13): the bundled sweep's one-at-a-time variants, observation noise as a
track option that reaches the simulation, the `variants` sweep key refused when bad, and the bench suite
writing its data, section and figure."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.batch import expand_cases, load_sweep
from jumpcli.bench import perturbation_kind, robustness_cases, robustness_summary, run_robustness_bench
from jumpcli.cli import app
from jumpcli.errors import InputError
from jumpcli.pipeline import SWEEP_NOISE_KEYS, track_options
from jumpcli.run.track import StateNoise

runner = CliRunner()

MOTIONS = ("forward_jump", "spin180", "backflip", "barrel_roll", "platform_jump", "gap_jump", "trot_gap")
KINDS = ("none", "push_40n", "push_80n", "mass_x0.85", "mass_x1.15", "payload_1.5kg", "inertia_x1.2",
         "friction_0.5", "delay_1tick", "delay_2ticks", "noise")
# TrackOptions fields by what they perturb: a variant must change the fields of one group only.
GROUPS = {"push": {"push_force_n", "push_direction"}, "mass": {"mass_scale"}, "payload": {"payload_kg"},
          "inertia": {"inertia_scale"}, "friction": {"friction_mu"}, "delay": {"state_delay_ticks"},
          "noise": {f"noise_{k}" for k in SWEEP_NOISE_KEYS} | {"seed"}}


def _options(case) -> dict:
    return track_options(case.controller, case.track_options).as_dict()


def test_robustness_sweep_runs_every_motion_under_one_perturbation_at_a_time() -> None:
    """The bundled sweep: 7 motions x 19 variants x (open loop, vboc, vboc-replan) = 399 cases with distinct, stable ids; every
    kind the issue names is there with its values; each variant changes one thing from the unperturbed case;
    every case's seed is fixed in the sweep (0, the noise cases 1, 2, 3)."""
    cases = expand_cases(load_sweep(Path("robustness")))
    assert len(cases) == 399 and len({c.case_id for c in cases}) == 399
    assert [c.case_id for c in cases] == [c.case_id for c in expand_cases(load_sweep(Path("robustness")))]
    assert tuple(dict.fromkeys(c.label.split(" ")[0] for c in cases)) == MOTIONS
    assert tuple(dict.fromkeys(c.controller for c in cases)) == ("open-loop", "vboc", "vboc-replan")
    assert tuple(dict.fromkeys(perturbation_kind(c.variant) for c in cases)) == KINDS
    per_motion = [c for c in cases if c.label.startswith("forward_jump ") and c.controller == "vboc"]
    opts = {c.variant: _options(c) for c in per_motion}
    assert len(opts) == 19
    none = opts["none"]
    assert none["push_force_n"] == 0 and none["mass_scale"] == 1 and none["state_delay_ticks"] == 0
    for name, o in opts.items():
        changed = {k for k in o if o[k] != none[k]}
        if name != "none":
            assert changed and any(changed <= g for g in GROUPS.values()), (name, changed)
        assert "seed" in dict(next(c for c in per_motion if c.variant == name).track)    # fixed, not a default
    pushes = {(o["push_force_n"], tuple(o["push_direction"])) for n, o in opts.items() if n.startswith("push")}
    assert pushes == {(f, d) for f in (40.0, 80.0) for d in ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                                             (0.0, -1.0, 0.0))}
    assert all(o["push_start_s"] == 0.1 and o["push_duration_s"] == 0.05 for o in opts.values())
    assert (opts["mass_x0.85"]["mass_scale"], opts["mass_x1.15"]["mass_scale"], opts["payload_1.5kg"]["payload_kg"],
            opts["inertia_x1.2"]["inertia_scale"], opts["friction_0.5"]["friction_mu"]) == (0.85, 1.15, 1.5, 1.2, 0.5)
    assert (opts["delay_1tick"]["state_delay_ticks"], opts["delay_2ticks"]["state_delay_ticks"]) == (1, 2)
    noisy = {n: o for n, o in opts.items() if perturbation_kind(n) == "noise"}
    assert sorted(o["seed"] for o in noisy.values()) == [1, 2, 3]
    assert all(o["noise_rot_rad"] > 0 and o["noise_com_vel_mps"] > 0 for o in noisy.values())
    assert {o["seed"] for n, o in opts.items() if n not in noisy} == {0}


def test_robustness_cases_restrict_to_motions_kinds_and_controllers() -> None:
    """The bench's subsets: one motion, a kind standing for its variants, one controller; unknown names refused."""
    cases = robustness_cases(["spin180"], ["none", "push_40n"], ["vboc"])
    assert [c.variant for c in cases] == ["none", "push_40n/+x", "push_40n/-x", "push_40n/+y", "push_40n/-y"]
    assert {c.controller for c in cases} == {"vboc"} and all(c.label.startswith("spin180 ") for c in cases)
    with pytest.raises(InputError, match="motion 'pronk_jump' is not in the robustness sweep"):
        robustness_cases(["pronk_jump"])
    with pytest.raises(InputError, match="no variant or kind 'push_60n'"):
        robustness_cases(variants=["push_60n"])


def test_noise_keys_are_the_state_noise_fields() -> None:
    """The sweep's track.noise keys (and --noise-<key> flags) are StateNoise's fields, each reaching TrackOptions."""
    assert SWEEP_NOISE_KEYS == tuple(f.name for f in dataclasses.fields(StateNoise))
    values = {k: 0.001 * (i + 1) for i, k in enumerate(SWEEP_NOISE_KEYS)}
    options = track_options("vboc", {"noise": values, "seed": 5})
    assert dataclasses.asdict(options.noise) == values and options.seed == 5


def test_vary_takes_dotted_track_keys_merged_over_the_track_section(tmp_path: Path) -> None:
    """`vary: track.push.direction` and `track.noise.rot_rad` vary one key each, the rest of `track.push` kept."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: spin180\ncontrollers: [vboc]\ntrack: {push: {force_n: 20, start_s: 0.05}}\n"
                     "vary:\n  track.push.direction: [[1, 0, 0], [0, 1, 0]]\n  track.noise.rot_rad: [0.0, 0.02]\n")
    cases = expand_cases(load_sweep(sweep))
    opts = [track_options("vboc", c.track_options) for c in cases]
    assert len(cases) == 4 and {o.push_force_n for o in opts} == {20.0} and {o.push_start_s for o in opts} == {0.05}
    assert {(o.push_direction, o.noise_rot_rad) for o in opts} == {
        (d, n) for d in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)) for n in (0.0, 0.02)}


def test_variants_run_one_at_a_time_and_name_their_rows(tmp_path: Path) -> None:
    """`variants` adds one case per name (not a product), merged over `track`; the name is in the case and its id."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: spin180\ncontrollers: [vboc]\ntrack: {seed: 4, push: {start_s: 0.05}}\n"
                     "variants:\n  none: {}\n  same: {}\n  push: {push: {force_n: 30}}\n  heavy: {mass_scale: 1.1}\n")
    cases = expand_cases(load_sweep(sweep))
    assert [c.variant for c in cases] == ["none", "same", "push", "heavy"]
    assert len({c.case_id for c in cases}) == 4            # the same options under two names: two cases
    push = track_options("vboc", cases[2].track_options)
    assert (push.push_force_n, push.push_start_s, push.seed, push.mass_scale) == (30.0, 0.05, 4, 1.0)
    assert track_options("vboc", cases[3].track_options).mass_scale == 1.1 and "(heavy)" in cases[3].label


BAD_VARIANTS = [
    ("empty", "variants: {}\n", r"variants: expected a non-empty mapping"),
    ("not a mapping", "variants: [a, b]\n", r"variants: expected a non-empty mapping"),
    ("bad name", "variants: {'a b': {}}\n", r"variants\.a b: a variant name is letters"),
    ("unknown option", "variants: {a: {mas_scale: 2}}\n", r"variants\.a\.mas_scale: unknown key \(did you mean 'mass_scale'\?\)"),
    ("bad value", "variants: {a: {mass_scale: 0}}\n", r"variants\.a\.mass_scale: must be >= 0\.1"),
    ("bad noise key", "variants: {a: {noise: {rot: 0.1}}}\n", r"variants\.a\.noise\.rot: unknown key"),
    ("negative noise", "variants: {a: {noise: {rot_rad: -1}}}\n", r"variants\.a\.noise\.rot_rad: must be >= 0"),
    ("noise not a mapping", "track: {noise: 0.1}\n", r"track\.noise: expected a mapping"),
    ("merged push without duration", "track: {push: {force_n: 10}}\nvariants: {a: {push: {duration_s: 0}}}\n",
     r"variants\.a\.push\.duration_s: must be > 0 s"),
    ("varied noise too large", "vary:\n  track.noise.rot_rad: [0.1, 1]\n", r"track\.noise\.rot_rad: must be >= 0 and <= 0\.5"),
]


@pytest.mark.parametrize("text,pattern", [b[1:] for b in BAD_VARIANTS], ids=[b[0] for b in BAD_VARIANTS])
def test_bad_variants_and_noise_are_refused_up_front(tmp_path: Path, text: str, pattern: str) -> None:
    """A bad `variants` section or noise value in a sweep: `batch` exits 2 with one line naming it, writes nothing."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: spin180\n" + text)
    out = tmp_path / "r.jsonl"
    result = runner.invoke(app, ["batch", str(sweep), "-o", str(out)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and __import__("re").search(pattern, lines[0]), lines
    assert not out.exists()


@pytest.fixture(scope="module")
def spin_plan(tmp_path_factory: pytest.TempPathFactory, robot) -> Path:
    """spin180 planned once, as a plan file for `jumpcli track`."""
    from jumpcli.plan.motion import bundled_motions, load_motion
    from jumpcli.plan.planfile import save_plan
    from jumpcli.plan.planner import plan_motion

    return save_plan(plan_motion(load_motion(bundled_motions()["spin180"]), robot),
                     tmp_path_factory.mktemp("noise") / "plan.npz")


def test_track_noise_reaches_the_simulation_reproducibly(spin_plan: Path, tmp_path: Path) -> None:
    """`track --noise-*` changes what the controllers see and so the run; the same seed gives the same run, another
    seed another; the rollout header records the noise and the table echoes it."""
    from jumpcli.run.rollout import load_rollout

    noise = ["--noise-rot-rad", "0.02", "--noise-omega-radps", "0.2", "--noise-com-vel-mps", "0.05"]

    def track(name: str, *args: str, table: bool = False):
        out = tmp_path / f"{name}.npz"
        result = runner.invoke(app, ["track", str(spin_plan), "-o", str(out), *args, *([] if table else ["--json"])],
                               env={"COLUMNS": "80"})
        assert result.exit_code in (0, 8), result.output
        return load_rollout(out), result.stdout

    noisy, _ = track("a", *noise, "--seed", "1")
    again, table = track("b", *noise, "--seed", "1", table=True)
    other, _ = track("c", *noise, "--seed", "2")
    exact, _ = track("d", "--seed", "1")
    assert noisy.options["noise_rot_rad"] == 0.02 and noisy.options["noise_omega_radps"] == 0.2
    assert noisy.options["noise_com_vel_mps"] == 0.05 and noisy.options["noise_foot_pos_m"] == 0.0
    assert exact.options["noise_rot_rad"] == 0.0
    np.testing.assert_array_equal(noisy.tau_cmd_nm, again.tau_cmd_nm)
    np.testing.assert_array_equal(noisy.qpos, again.qpos)
    assert not np.array_equal(noisy.tau_cmd_nm, exact.tau_cmd_nm)
    assert not np.array_equal(noisy.tau_cmd_nm, other.tau_cmd_nm)
    text = " ".join(table.split())
    assert "state seen 0 ticks late, noise rot_rad 0.02, com_vel_mps 0.05, omega_radps 0.2" in text, text


def test_robustness_summary_means_by_kind_and_controller() -> None:
    """Per kind and controller: success rate, mean % over the travelling jumps that touched down, mean m over
    those in place, the ones that never landed counted apart, and which motions failed."""
    def row(motion, variant, success, pct, m, landed=True):
        return {"motion": motion, "variant": variant, "kind": perturbation_kind(variant), "controller": "vboc",
                "success": success, "touched_down": landed, "landing_error_pct": pct, "landing_error_horizontal_m": m}

    rows = [row("fwd", "push_40n/+x", True, 2.0, 0.01), row("fwd", "push_40n/-x", False, 6.0, 0.03),
            row("spin", "push_40n/+x", True, None, 0.02), row("spin", "push_40n/-x", False, None, None, False),
            row("fwd", "none", True, 1.0, 0.005)]
    (push, none) = robustness_summary(rows)
    assert (push["kind"], push["cases"], push["succeeded"], push["success_rate"]) == ("push_40n", 4, 2, 0.5)
    assert push["mean_error_pct"] == pytest.approx(4.0) and push["travelling_landed"] == 2
    assert push["mean_error_m"] == pytest.approx(0.02) and push["in_place_landed"] == 1
    assert push["not_landed"] == 1 and push["failed_motions"] == {"fwd": 1, "spin": 1}
    assert none["kind"] == "none" and none["mean_error_m"] is None and none["failed_motions"] == {}


def test_robustness_bench_writes_its_data_section_and_figure(tmp_path: Path) -> None:
    """`run_robustness_bench` on one motion, two perturbations and one controller: the JSON and CSV rows (one per
    case, with motion, variant, kind, outcome), the summary, the markdown section between its markers (others
    kept) and the PNG, all through the batch runner."""
    out = tmp_path / "BENCH.md"
    out.write_text("# Benchmarks\n\n<!-- planning:start -->\nplanning stays\n<!-- planning:end -->\n")
    data = tmp_path / "data"
    figure = tmp_path / "docs" / "robustness.png"
    res = run_robustness_bench(out, data, workers=1, figure=figure, motions=["forward_jump"],
                               variants=["none", "mass_x1.15"], controllers=["vboc"])
    saved = json.loads((data / "robustness.json").read_text())
    assert saved["rows"] == res["rows"] and saved["summary"] == res["summary"]
    assert [(r["motion"], r["variant"], r["kind"], r["controller"]) for r in saved["rows"]] == [
        ("forward_jump", "none", "none", "vboc"), ("forward_jump", "mass_x1.15", "mass_x1.15", "vboc")]
    assert all(r["status"] == "ok" and r["touched_down"] and r["landing_error_pct"] is not None
               for r in saved["rows"])
    assert saved["meta"]["cases"] == 2 and saved["meta"]["variants"]["mass_x1.15"] == {"mass_scale": 1.15}
    assert [s["kind"] for s in saved["summary"]] == ["none", "mass_x1.15"]
    csv_lines = (data / "robustness.csv").read_text().splitlines()
    assert len(csv_lines) == 3 and csv_lines[0].startswith("motion,variant,kind,controller,")
    text = out.read_text()
    assert "planning stays" in text
    section = text[text.index("<!-- robustness:start -->"):text.index("<!-- robustness:end -->")]
    assert "## Robustness" in section and saved["meta"]["date_utc"] in section and saved["meta"]["machine"] in section
    assert "| mass_x1.15 | vboc | 1 |" in section and "| none | vboc | 1 |" in section
    assert f"({figure})" in section
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_figures_are_drawn_beside_the_report(tmp_path: Path) -> None:
    """A bench figure's default path is relative to the report: `-o elsewhere/B.md` draws it in elsewhere/docs/
    (so the report's link works), not in the checkout's docs/."""
    from jumpcli.bench import _optional_figure

    drawn: list[Path] = []
    out = tmp_path / "elsewhere" / "B.md"
    link = _optional_figure(out, Path("docs/robustness.png"), drawn.append)
    assert link == Path("docs/robustness.png") and drawn == [tmp_path / "elsewhere" / "docs" / "robustness.png"]
    assert _optional_figure(out, None, drawn.append) is None and len(drawn) == 1
