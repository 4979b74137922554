"""The study figure (the paper's Fig. 5, `batch --figure`, docs/paper_study.png) drawn from a few result rows:
one colourbar, panels sized to the targets, legends off the data, the directions told apart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.report.figures import draw_landing_study, plot_landing_study

DIRECTIONS_DEG = (0, 45, -45, 90, -90)
DISTANCES_M = (0.2, 0.4)


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    """Batch rows of the study's shape: 5 directions x 2 distances x 2 controllers, from the start (0, 0)."""
    out = []
    for c, scale in (("open-loop", 10.0), ("vboc", 3.0)):
        for k, d in enumerate(DIRECTIONS_DEG):
            for dist in DISTANCES_M:
                target = np.array([dist * math.cos(math.radians(d)), dist * math.sin(math.radians(d))])
                err_pct = scale * (1.0 + 0.1 * k) * (1.0 + dist)
                miss = target * (1.0 + err_pct / 100.0)                  # overshoot along the direction
                out.append({"controller": c, "target_landing": [*target, 0.29], "touchdown_com": [*miss, 0.28],
                            "start_com": [0.0, 0.0, 0.21], "landing_error_pct": err_pct, "jump_distance_m": dist,
                            "success": True, "status": "ok"})
    out.append({"controller": "vboc", "target_landing": [0.3, 0.0, 0.29], "touchdown_com": None,
                "landing_error_pct": None, "jump_distance_m": 0.3, "success": False, "status": "ok"})
    return out


@pytest.fixture(scope="module")
def figure(rows):
    fig = draw_landing_study(rows, title="study")
    fig.canvas.draw()
    yield fig
    import matplotlib.pyplot as plt

    plt.close(fig)


def _target_axes(fig) -> list:
    return [ax for ax in fig.axes if ax.get_title().endswith("%") and ":" in ax.get_title()]


def test_one_colourbar_on_one_scale(figure, rows) -> None:
    """One colourbar serves every controller's panel: the same 0..max error scale everywhere."""
    colourbars = [ax for ax in figure.axes if ax.get_label() == "<colorbar>"]
    assert len(colourbars) == 1
    panels = _target_axes(figure)
    assert [ax.get_title().split(":")[0] for ax in panels] == ["open-loop", "vboc"]
    vmax = max(r["landing_error_pct"] for r in rows if r["landing_error_pct"] is not None)
    for ax in panels:
        mapped = [c for c in ax.collections if c.get_array() is not None]
        assert {(c.norm.vmin, c.norm.vmax) for c in mapped} == {(0.0, vmax)}


def test_directions_are_told_apart_by_marker(figure, rows) -> None:
    """Each direction's targets have their own marker, in both controllers' panels, coloured by their own errors."""
    for ax in _target_axes(figure):
        controller = ax.get_title().split(":")[0]
        mapped = [c for c in ax.collections if c.get_array() is not None]
        assert len(mapped) == len(DIRECTIONS_DEG)
        shapes = {tuple(np.round(c.get_paths()[0].vertices, 6).ravel()) for c in mapped}
        assert len(shapes) == len(DIRECTIONS_DEG)
        errors = sorted(v for c in mapped for v in c.get_array())
        assert errors == pytest.approx(sorted(r["landing_error_pct"] for r in rows
                                              if r["controller"] == controller and r["landing_error_pct"] is not None))
    labels = [t.get_text() for t in figure.legends[0].get_texts()]
    assert labels == [f"{d:+d} deg" for d in sorted(DIRECTIONS_DEG)] + ["touchdown"]


def test_legends_are_off_the_targets(figure) -> None:
    """No legend box overlaps a panel of targets."""
    renderer = figure.canvas.get_renderer()
    legends = list(figure.legends) + [ax.get_legend() for ax in figure.axes if ax.get_legend() is not None]
    assert len(legends) == 2
    for ax in _target_axes(figure):
        panel = ax.get_window_extent(renderer)
        for legend in legends:
            assert not legend.get_window_extent(renderer).overlaps(panel)


def test_panels_fill_the_figure(figure) -> None:
    """The target panels, sized to the targets' extent, leave no blank gap between them and the next panel."""
    boxes = sorted((ax.get_position() for ax in figure.axes), key=lambda b: b.x0)
    gaps = [b.x0 - a.x1 for a, b in zip(boxes, boxes[1:])]
    assert max(gaps) < 0.1              # the space of a tick-label column (the old layout left 0.2)
    assert sum(b.width for b in boxes) > 0.65


def test_written_as_a_png(rows, tmp_path) -> None:
    """plot_landing_study writes the PNG (parents created) and nothing else."""
    path = plot_landing_study(rows, tmp_path / "figs" / "study.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in path.parent.iterdir()] == ["study.png"]
