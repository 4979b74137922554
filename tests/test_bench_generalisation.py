"""The generalisation bench's summary and its BENCHMARKS.md section, on hand-made rows (no simulation)."""

from __future__ import annotations

from pathlib import Path

import pytest

from jumpcli.bench import _generalisation_markdown, summarise_generalisation, write_section
from jumpcli.generalisation import draw_motions, generalisation_family, sweep_text


def _row(label: str, ctrl: str, status: str = "ok", success: bool = True, pct: float | None = None,
         dist: float = 0.5, horiz: float | None = None) -> dict:
    return {"label": label, "controller": ctrl, "status": status, "success": success,
            "landing_error_pct": pct, "jump_distance_m": dist, "landing_error_horizontal_m": horiz,
            "failures": [] if success else ["tipped over: roll 80 deg"], "error": None if status == "ok" else "too far"}


ROWS = [
    _row("g000_forward", "vboc", pct=2.0),
    _row("g001_forward", "vboc", pct=4.0),
    _row("g002_spin", "vboc", dist=0.0, horiz=0.02, pct=None),
    _row("g003_run_bound", "vboc", success=False, pct=30.0),
    _row("g004_forward", "vboc", status="error", success=False),
    _row("g000_forward", "open-loop", pct=10.0),
]


def test_family_is_the_label_after_its_index() -> None:
    assert generalisation_family("g012_run_gap") == "run_gap"
    assert generalisation_family("flip") == "flip"


def test_summary_counts_refusals_apart_and_splits_travel_from_in_place() -> None:
    s = summarise_generalisation(ROWS)
    allv = s["vboc"]["all"]
    assert (allv["cases"], allv["refused"], allv["planned"], allv["success"]) == (5, 1, 4, 3)
    assert allv["success_rate"] == pytest.approx(0.75)
    # the travelling mean covers every planned travelling case, the failed one included
    assert allv["mean_error_pct"] == pytest.approx((2.0 + 4.0 + 30.0) / 3)
    assert allv["mean_error_in_place_m"] == pytest.approx(0.02)
    fwd = s["vboc"]["forward"]
    assert (fwd["cases"], fwd["refused"], fwd["success"]) == (3, 1, 2)
    assert s["open-loop"]["all"]["mean_error_pct"] == pytest.approx(10.0)


def test_markdown_section_names_every_family_and_the_bad_cases(tmp_path: Path) -> None:
    summary = summarise_generalisation(ROWS)
    res = {"meta": {"date_utc": "2026-12-17 00:00 UTC", "machine": "test", "workers": 2, "cases": len(ROWS)},
           "wall_s": 12.0, "summary": summary, "figure": None}
    text = _generalisation_markdown(res, ROWS)
    assert isinstance(text, str) and text.startswith("## Generalisation")
    for fam in ("forward", "spin", "run_bound", "**all**"):
        assert f"| {fam} |" in text
    assert "3 of 4 planned succeed (75 %)" in text
    assert "`g003_run_bound` (failed): tipped over" in text and "`g004_forward` (refused): too far" in text
    out = tmp_path / "B.md"
    write_section(out, "generalisation", text)
    write_section(out, "generalisation", text)  # replaces, does not append twice
    assert out.read_text().count("## Generalisation") == 1


def test_draws_for_a_robot_keep_within_its_top_speed() -> None:
    """Drawn for the Go1 (top speed 1.25 m/s), no running jump asks more of it, and every other draw is the
    default's; drawn for the Mini Cheetah (1.3 m/s, the range's top), the draws are the bundled sweep's."""
    default, go1 = draw_motions(5150, 48), draw_motions(5150, 48, top_speed_mps=1.25)
    speeds = [m["initial"]["speed"] for m in go1 if "initial" in m]
    assert speeds and max(speeds) <= 1.25 and max(m["initial"]["speed"] for m in default if "initial" in m) > 1.25
    assert [m for m in go1 if "initial" not in m] == [m for m in default if "initial" not in m]
    bundled = (Path(__file__).resolve().parent.parent / "jumpcli" / "motions" / "sweeps" / "generalisation.yaml")
    assert sweep_text() == bundled.read_text()
    assert sweep_text(robot="mini_cheetah").replace("  robot: mini_cheetah\n", "") == bundled.read_text()
