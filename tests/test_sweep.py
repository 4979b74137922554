"""Sweep files: expansion into cases, stable ids, and one clear line for bad sweeps."""

from __future__ import annotations

from pathlib import Path

import pytest

from jumpcli.batch import expand_cases, load_sweep
from jumpcli.errors import InputError
from jumpcli.plan.motion import bundled_motions_dir, motion_from_text

PAPER = bundled_motions_dir() / "sweeps" / "paper_study.yaml"


def test_paper_study_has_40_jumps_per_controller():
    """The bundled paper study expands to 40 distinct valid motions, each under VBOC and open loop."""
    cases = expand_cases(load_sweep(PAPER))
    assert len(cases) == 80
    assert {c.controller for c in cases} == {"vboc", "open-loop"}
    targets = {motion_from_text(c.motion_text).landing.target_xy_m for c in cases}
    assert len(targets) == 40
    assert len({c.case_id for c in cases}) == 80


def test_case_ids_are_stable():
    """Expanding the same sweep twice gives the same case ids (what --resume relies on)."""
    assert [c.case_id for c in expand_cases(load_sweep(PAPER))] == [c.case_id for c in expand_cases(load_sweep(PAPER))]


def test_vary_track_options_and_motion_keys(tmp_path):
    """`vary` takes the Cartesian product of motion keys and track options."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: spin180\ncontrollers: [vboc]\nvary:\n  rotation.angle_deg: [90, 180]\n"
                     "  track.friction: [0.8, 1.5]\n  track.seed: [1, 2]\n")
    cases = expand_cases(load_sweep(sweep))
    assert len(cases) == 8
    angles = {motion_from_text(c.motion_text).rotation.angle_deg for c in cases}
    assert angles == {90.0, 180.0}
    assert {c.track_options["friction"] for c in cases} == {0.8, 1.5}


BAD = [
    ("unknown key", "name: s\nbase: spin180\nvary_: {}\n", r"vary_: unknown key \(did you mean 'vary'\?\)"),
    ("empty range", "name: s\nbase: spin180\nvary:\n  rotation.angle_deg: []\n", r"vary\.rotation\.angle_deg: expected a non-empty list"),
    ("unknown vary key", "name: s\nbase: spin180\nvary:\n  rotaton.angle_deg: [1]\n", r"vary\.rotaton\.angle_deg: unknown key"),
    ("unknown track option", "name: s\nbase: spin180\nvary:\n  track.frction: [1]\n", r"vary\.track\.frction: unknown track option"),
    ("unknown controller", "name: s\nbase: spin180\ncontrollers: [lqr]\n", r"controllers: unknown controller 'lqr'"),
    ("description not text", "name: s\ndescription: {a: 1}\nbase: spin180\n", r"description: expected text, got a mapping"),
    ("vary not a mapping", "name: s\nbase: spin180\nvary: -1\n", r"vary: expected a mapping, got int -1"),
    ("no base", "name: s\n", r"base: give either"),
    ("bad base", "name: s\nbase: nosuchmotion\n", r"s\.yaml: base: nosuchmotion: no such motion file"),
    ("bad motion in a list", "name: s\nmotions: [spin180, nosuch]\n", r"s\.yaml: motions\[1\]: nosuch: no such motion"),
    ("too many combinations", "name: s\nbase: spin180\nvary:\n  physics.mu: [" + ", ".join(["1.0"] * 101)
     + "]\n  rotation.angle_deg: [" + ", ".join(["90"] * 100) + "]\n",
     r"vary: expands to 10,100 combinations, more than the 10,000 cases a sweep may have"),
]


@pytest.mark.parametrize("case,text,pattern", BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_is_refused(tmp_path, case, text, pattern):
    """Each bad sweep raises InputError with one line naming the field."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text(text)
    with pytest.raises(InputError, match=pattern) as info:
        load_sweep(sweep)
    assert "\n" not in str(info.value)


_RUN = ("  - name: {name}\n    gait: trot\n    initial: {{speed: {speed}}}\n    landing: {{target: [1.5, 0.0]}}\n"
        "    obstacle: {{kind: gap, distance: 3.2, width: 0.17}}\n")


def test_a_motion_beyond_the_override_robot_is_its_cases_refusal(tmp_path):
    """A suite written for the Mini Cheetah runs on the Go1 (`--robot go1`): a run-up within the Mini Cheetah's
    top speed (1.3 m/s) but past the Go1's (1.25) is that case's InputError row, not the whole batch's error;
    a motion bad for its own robot still refuses the batch."""
    from jumpcli.batch import run_case

    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\ncontrollers: [vboc]\nmotions:\n" + _RUN.format(name="fast", speed=1.28)
                     + _RUN.format(name="ok", speed=1.0))
    load_sweep(sweep)
    cases = expand_cases(load_sweep(sweep, robot="go1"))
    assert [c.label for c in cases] == ["fast", "ok"]
    row = run_case(cases[0])
    assert row["status"] == "InputError" and "initial.speed: the trot of go1" in row["error"]
    sweep.write_text("name: s\ncontrollers: [vboc]\nmotions:\n" + _RUN.format(name="fast", speed=1.35))
    with pytest.raises(InputError, match=r"motions\[0\]\): initial.speed: the trot of mini_cheetah"):
        load_sweep(sweep, robot="go1")
