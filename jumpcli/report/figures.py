"""Static figures (PNG): the paper's Fig. 5 of a batch, Fig. 6 of a running jump's takeoff, the robustness
benchmark's success and error per perturbation.

The only module of jumpcli that imports matplotlib, an optional extra (``pip install jumpcli[plot]``):
:func:`require_matplotlib` fails with an InputError before any work when it is missing. Every
figure is written atomically (a temporary file next to it, renamed over it once complete).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from jumpcli.errors import InputError

if TYPE_CHECKING:
    from jumpcli.report.comparison import TakeoffComparison


def require_matplotlib() -> Any:
    """``matplotlib.pyplot`` on the Agg backend; InputError (before any work) when it is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("--figure needs matplotlib: pip install 'jumpcli[plot]'") from None
    return plt


# Markers telling the study's directions apart (desired landing direction, deg, sorted).
_DIRECTION_MARKERS: tuple[str, ...] = ("o", "^", "v", "s", "D", "P", "X", "*", "h", "<", ">")
_STUDY_CMAP = "viridis"


def _direction_deg(xy: np.ndarray) -> np.ndarray:
    """(k,) direction of each desired landing displacement (k, 2), deg, rounded to a whole degree."""
    return np.round(np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))).astype(int)


# The most a plane panel of the landing study may be longer along one axis than along the other.
_PLANE_ASPECT_MAX: float = 2.0


def draw_landing_study(rows: Sequence[dict[str, Any]], title: str = "Landing error") -> Any:
    """The paper's Fig. 5 as a matplotlib Figure: landing error (% of jump distance) against the
    desired landing position.

    Left, one panel per controller: the desired landing points in the plane (relative to the
    start), coloured by error on one colour scale (one colourbar for all), each joined to its
    touchdown point (x); each direction of the study has its own marker. Right: error against
    jump distance, controllers by colour, directions by the same markers. The legends sit below
    the panels, off the data; the panels are sized to the targets' extent (no blank space), but at most
    twice as long one way as the other (targets on one line get room across it).

    Raises:
        InputError: matplotlib is missing, or no row landed.
    """
    plt = require_matplotlib()
    ok = [r for r in rows if r.get("landing_error_pct") is not None and r.get("target_landing") is not None
          and r.get("touchdown_com") is not None]
    if not ok:
        raise InputError("no landed jump to plot")
    controllers = sorted({r["controller"] for r in ok})

    def rel(r: dict[str, Any], key: str) -> np.ndarray:
        return np.asarray(r[key][:2], dtype=float) - np.asarray(r.get("start_com", [0.0, 0.0, 0.0])[:2], dtype=float)

    tgt_all = np.array([rel(r, "target_landing") for r in ok])
    td_all = np.array([rel(r, "touchdown_com") for r in ok])
    directions = sorted(set(_direction_deg(tgt_all).tolist()))
    marker = {d: _DIRECTION_MARKERS[i % len(_DIRECTION_MARKERS)] for i, d in enumerate(directions)}
    pts = np.vstack([tgt_all, td_all])
    pad = 0.05 * float(np.ptp(pts, axis=0).max() or 1.0)
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    # A plane panel is at most twice as wide as high, or high as wide: targets along one line (one
    # direction, or one target) get room across it rather than a sliver of a figure metres wide.
    span = hi - lo
    short = int(np.argmin(span))
    grow = max(span.max() / _PLANE_ASPECT_MAX - span[short], 0.0) / 2.0
    lo[short], hi[short] = lo[short] - grow, hi[short] + grow
    aspect = float((hi[0] - lo[0]) / (hi[1] - lo[1]))          # width / height of a plane panel
    n = len(controllers)
    height = 4.8
    fig, axes = plt.subplots(1, n + 1, figsize=(height * aspect * n + 1.2 + 4.6, height + 1.0), squeeze=False,
                             gridspec_kw={"width_ratios": [aspect] * n + [1.3]}, layout="constrained")
    axes = axes[0]
    vmax = max(r["landing_error_pct"] for r in ok)
    sc = None
    for ax, controller in zip(axes, controllers):
        rs = [r for r in ok if r["controller"] == controller]
        tgt = np.array([rel(r, "target_landing") for r in rs])
        td = np.array([rel(r, "touchdown_com") for r in rs])
        err = np.array([r["landing_error_pct"] for r in rs])
        # Where it actually came down, joined to its target: the error vector the colour measures.
        for a, b in zip(tgt, td):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.4", lw=0.8, zorder=2)
        ax.scatter(td[:, 0], td[:, 1], marker="x", color="0.2", s=14, zorder=4)
        dirs = _direction_deg(tgt)
        for d in directions:
            sel = dirs == d
            if sel.any():
                sc = ax.scatter(tgt[sel, 0], tgt[sel, 1], c=err[sel], cmap=_STUDY_CMAP, vmin=0, vmax=vmax, s=60,
                                marker=marker[d], edgecolors="0.15", linewidths=0.4, zorder=3)
        ax.set_title(f"{controller}: mean {err.mean():.1f} %")
        ax.set_xlabel("desired landing x (m)")
        ax.set_ylabel("desired landing y (m)")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
    fig.colorbar(sc, ax=list(axes[:n]), label="landing error (% of jump distance)", shrink=0.9)
    ax = axes[-1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, controller in enumerate(controllers):
        rs = [r for r in ok if r["controller"] == controller]
        dist = np.array([r["jump_distance_m"] for r in rs])
        err = np.array([r["landing_error_pct"] for r in rs])
        dirs = _direction_deg(np.array([rel(r, "target_landing") for r in rs]))
        for d in directions:
            sel = dirs == d
            if sel.any():
                ax.scatter(dist[sel], err[sel], s=25, marker=marker[d], color=colors[i % len(colors)])
        ax.scatter([], [], s=25, marker="o", color=colors[i % len(colors)], label=controller)
    ax.set_xlabel("jump distance (m)")
    ax.set_ylabel("landing error (% of jump distance)")
    ax.yaxis.tick_right()                          # its scale apart from the colourbar's, on the left
    ax.yaxis.set_label_position("right")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=max(1, len(controllers)), fontsize=8,
              frameon=False)
    handles = [plt.Line2D([], [], ls="", marker=marker[d], color="0.3", label=f"{d:+d} deg") for d in directions]
    handles.append(plt.Line2D([], [], ls="", marker="x", color="0.2", label="touchdown"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False,
               title="desired landing direction", title_fontsize=8)
    fig.suptitle(title)
    return fig


def plot_landing_study(rows: Sequence[dict[str, Any]], path: Path, title: str = "Landing error") -> Path:
    """:func:`draw_landing_study` written to ``path`` (PNG), atomically."""
    plt = require_matplotlib()
    return _save(plt, draw_landing_study(rows, title), path)


def _save(plt: Any, fig: Any, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (PNG) atomically (:func:`jumpcli.atomic.atomic_path`); no partial file on error."""
    from jumpcli.atomic import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path


_FIG6_ROLLOUT_COLORS = {"vboc": "#1f77b4", "open-loop": "#ff7f0e"}
_FIG6_OTHER_COLORS = ("#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
_OBSTACLE_COLOR = "#8c6d4f"


def draw_takeoff_comparison(comparison: TakeoffComparison, title: str | None = None) -> Any:
    """The paper's Fig. 6 as a matplotlib Figure: a running jump's takeoff, reference vs VBOC vs open
    loop vs the optimisation.

    Six panels (:data:`jumpcli.report.comparison.FIG6_LAYOUT`) over ``comparison.window_s`` from the start
    of each run's takeoff (s): COM x, COM z (m), pitch (deg) on top; COM velocity x, z (m/s) and
    pitch rate (deg/s) below; world frame, body-frame rate (:mod:`jumpcli.report.comparison`). The
    reference is dashed, the optimisation's knots are dots, each rollout a solid line, a failed
    one labelled with what went wrong first and drawn thinner; a triangle marks each touchdown
    (the rollouts' measured ones, the reference's predicted one), a dotted line the plan's
    liftoff. The obstacle is drawn where it is: its x extent as a band on the COM x panel, a
    hurdle's or platform's height as a line on the COM z panel. Notes (a plan that could not be
    recovered) go under the panels.

    Raises:
        InputError: matplotlib is not installed, or the comparison holds no rollout.
    """
    from jumpcli.report.comparison import FIG6_LAYOUT, KIND_OPTIMIZATION, KIND_REFERENCE, KIND_ROLLOUT, QUANTITY_LABELS

    plt = require_matplotlib()
    rollouts = comparison.of_kind(KIND_ROLLOUT)
    if not rollouts:
        raise InputError(f"{comparison.motion}: no rollout to draw in the takeoff comparison")
    fig, axes = plt.subplots(len(FIG6_LAYOUT), len(FIG6_LAYOUT[0]), figsize=(13, 7.4), sharex=True,
                             layout="constrained")
    colors: dict[str, str] = {}
    spare = list(_FIG6_OTHER_COLORS)
    for s in rollouts:
        known = _FIG6_ROLLOUT_COLORS.get(s.controller)
        colors[s.source] = known if known and known not in colors.values() else spare.pop(0) if spare else "0.5"
    liftoffs = sorted({float(s.t_s[-1]) for s in comparison.of_kind(KIND_OPTIMIZATION)})
    ob = comparison.obstacle

    def touchdown(ax: Any, s: Any, q: str, color: str) -> None:
        t = s.touchdown_t_s
        if t is not None and s.t_s[0] <= t <= min(float(s.t_s[-1]), comparison.window_s):
            ax.plot([t], [np.interp(t, s.t_s, s.values[q])], ls="", marker="v", ms=7, color=color,
                    markeredgecolor="k", markeredgewidth=0.6, zorder=5)

    for row, quantities in zip(axes, FIG6_LAYOUT):
        for ax, q in zip(row, quantities):
            if ob is not None and ob.kind != "none" and q == "com_x_m":
                ax.axhspan(ob.near_edge_m, ob.far_edge_m, color=_OBSTACLE_COLOR, alpha=0.25, lw=0,
                           label=f"{ob.kind}: x {ob.near_edge_m:.2f}-{ob.far_edge_m:.2f} m")
            if ob is not None and ob.kind in ("hurdle", "platform") and q == "com_z_m":
                ax.axhline(ob.height_m, color=_OBSTACLE_COLOR, lw=1.2, label=f"{ob.kind} top {ob.height_m:.2f} m")
            for s in comparison.of_kind(KIND_REFERENCE):
                ax.plot(s.t_s, s.values[q], color="0.35", ls="--", lw=1.6, label=s.label)
                touchdown(ax, s, q, "0.35")
            for s in rollouts:
                label = s.label if s.failure is None else f"{s.label}: FAILED, {s.failure}"
                ax.plot(s.t_s, s.values[q], color=colors[s.source], lw=1.4 if s.failure is None else 1.0,
                        label=label)
                touchdown(ax, s, q, colors[s.source])
            for s in comparison.of_kind(KIND_OPTIMIZATION):
                ax.plot(s.t_s, s.values[q], color="k", lw=0.6, marker="o", ms=3.5, label=s.label)
            for t in liftoffs:
                ax.axvline(t, color="0.6", ls=":", lw=1.0)
            ax.set_ylabel(QUANTITY_LABELS[q])
            ax.set_xlim(0.0, comparison.window_s)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time since the start of takeoff (s)")
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    handles.append(plt.Line2D([], [], ls="", marker="v", color="0.5", markeredgecolor="k", markeredgewidth=0.6))
    labels.append("touchdown")
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=8, frameon=False)
    fig.suptitle(title or f"{comparison.motion}: takeoff tracking, reference vs VBOC vs open loop (Fig. 6); "
                          f"dotted: planned liftoff")
    if comparison.notes:
        fig.text(0.01, 0.005, "\n".join(comparison.notes), fontsize=7, va="bottom", ha="left", color="0.3")
    return fig


def plot_takeoff_comparison(comparison: TakeoffComparison, path: Path, title: str | None = None) -> Path:
    """:func:`draw_takeoff_comparison` written to ``path`` (PNG), atomically.

    Raises:
        InputError: matplotlib is not installed, or the comparison holds no rollout.
    """
    plt = require_matplotlib()
    return _save(plt, draw_takeoff_comparison(comparison, title), path)


def draw_generalisation(rows: Sequence[dict[str, Any]], summary: dict[str, Any]) -> Any:
    """Success rate (of the planned cases) and landing error per motion family, per controller; the refused
    share as a hatched bar. ``summary`` is :func:`jumpcli.bench.summarise_generalisation`'s."""
    plt = require_matplotlib()
    ctrls = list(summary)
    fams = sorted({f for c in summary.values() for f in c if f != "all"})
    fig, (ax_s, ax_e) = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / max(len(ctrls), 1)
    x = np.arange(len(fams))
    for j, ctrl in enumerate(ctrls):
        rate = [100 * (summary[ctrl][f]["success_rate"] or 0.0) for f in fams]
        refused = [100 * summary[ctrl][f]["refused"] / max(summary[ctrl][f]["cases"], 1) for f in fams]
        ax_s.bar(x + j * width, rate, width, label=f"{ctrl}: success of planned")
        ax_s.bar(x + j * width, refused, width, bottom=[100 - r for r in refused], fill=False, hatch="//",
                 label=f"{ctrl}: refused (share of cases)" if j == 0 else None)
        for r in rows:
            if r["controller"] != ctrl or r["status"] != "ok" or r.get("landing_error_horizontal_m") is None:
                continue
            from jumpcli.generalisation import generalisation_family

            i = fams.index(generalisation_family(r["label"]))
            ax_e.scatter(i + j * width, 100 * r["landing_error_horizontal_m"], s=12,
                         marker="o" if r.get("success") else "x", color=f"C{j}")
    for ax in (ax_s, ax_e):
        ax.set_xticks(x + width * (len(ctrls) - 1) / 2, fams, rotation=30, ha="right")
    ax_s.set_ylabel("%")
    ax_s.set_ylim(0, 105)
    ax_s.set_title("success (of the planned cases) per family")
    ax_s.legend(fontsize=8, loc="lower left")
    ax_e.set_ylabel("horizontal landing error, cm")
    ax_e.set_yscale("log")
    ax_e.set_title("landing error per case (x: failed)")
    fig.tight_layout()
    return fig


def plot_generalisation(rows: Sequence[dict[str, Any]], summary: dict[str, Any], path: Path) -> Path:
    """:func:`draw_generalisation` written to ``path`` (PNG), atomically."""
    plt = require_matplotlib()
    return _save(plt, draw_generalisation(rows, summary), path)


def draw_robustness(summary: Sequence[dict[str, Any]], title: str | None = None) -> Any:
    """The robustness benchmark as a matplotlib Figure: per perturbation kind (rows, in the order given)
    and controller (bars), three panels: success rate (%), mean landing error of the jumps that travel
    (% of the jump distance) and of those in place (cm). A kind with no landed case of a kind of jump has
    no bar there; each bar is labelled with its value.

    ``summary``: one mapping per (kind, controller) with ``kind``, ``controller``, ``cases``,
    ``success_rate`` (0-1), ``mean_error_pct`` and ``mean_error_m`` (None: no landed case), as
    :func:`jumpcli.bench.robustness_summary` gives.

    Raises:
        InputError: matplotlib is missing, or ``summary`` is empty.
    """
    plt = require_matplotlib()
    if not summary:
        raise InputError("no robustness case to plot")
    kinds = list(dict.fromkeys(s["kind"] for s in summary))
    controllers = list(dict.fromkeys(s["controller"] for s in summary))
    by = {(s["kind"], s["controller"]): s for s in summary}
    panels = (("success_rate", 100.0, "success (%)", "{:.0f}"),
              ("mean_error_pct", 1.0, "mean landing error, travelling (% of distance)", "{:.1f}"),
              ("mean_error_m", 100.0, "mean landing error, in place (cm)", "{:.1f}"))
    fig, axes = plt.subplots(1, len(panels), figsize=(13, 0.32 * len(kinds) * len(controllers) + 2.0),
                             sharey=True, layout="constrained")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    height = 0.8 / len(controllers)
    y = np.arange(len(kinds), dtype=float)
    for ax, (key, scale, label, fmt) in zip(axes, panels):
        for i, c in enumerate(controllers):
            vals = [by.get((k, c), {}).get(key) for k in kinds]
            pos = y - 0.4 + height * (i + 0.5)
            shown = [(p, v * scale) for p, v in zip(pos, vals) if v is not None]
            if shown:
                bars = ax.barh([p for p, _ in shown], [v for _, v in shown], height=height * 0.9,
                               color=colors[i % len(colors)], label=c)
                ax.bar_label(bars, labels=[fmt.format(v) for _, v in shown], padding=2, fontsize=7)
        ax.set_xlabel(label)
        ax.grid(True, axis="x", alpha=0.3)
        ax.margins(x=0.15)
    axes[0].set_xlim(0, 115)
    axes[0].set_yticks(y, [f"{k} ({by[(k, controllers[0])]['cases'] if (k, controllers[0]) in by else '-'})"
                           for k in kinds])
    axes[0].invert_yaxis()
    axes[0].set_ylabel("perturbation (cases per controller)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(controllers), fontsize=8, frameon=False)
    fig.suptitle(title or "Robustness: one perturbation at a time, success and mean landing error")
    return fig


def plot_robustness(summary: Sequence[dict[str, Any]], path: Path, title: str | None = None) -> Path:
    """:func:`draw_robustness` written to ``path`` (PNG), atomically."""
    plt = require_matplotlib()
    return _save(plt, draw_robustness(summary, title), path)
