"""Static figures (PNG): the paper's Fig. 5 of a batch, Fig. 6 of a running jump's takeoff.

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
    from jumpcli.comparison import TakeoffComparison


def require_matplotlib() -> Any:
    """``matplotlib.pyplot`` on the Agg backend; InputError (before any work) when it is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("--figure needs matplotlib: pip install 'jumpcli[plot]'") from None
    return plt


def plot_landing_study(rows: Sequence[dict[str, Any]], path: Path, title: str = "Landing error") -> Path:
    """The paper's Fig. 5: landing error (% of jump distance) against the desired landing position.

    Left: desired landing points in the plane (relative to the start), coloured by error and
    joined to the touchdown point (x), one panel per controller.
    Right: error against jump distance for every controller. Written atomically.
    """
    plt = require_matplotlib()
    ok = [r for r in rows if r.get("landing_error_pct") is not None and r.get("target_landing") is not None
          and r.get("touchdown_com") is not None]
    if not ok:
        raise InputError("no landed jump to plot")
    controllers = sorted({r["controller"] for r in ok})
    fig, axes = plt.subplots(1, len(controllers) + 1, figsize=(5 * (len(controllers) + 1), 4.5))
    vmax = max(r["landing_error_pct"] for r in ok)
    for ax, controller in zip(axes, controllers):
        rs = [r for r in ok if r["controller"] == controller]
        start = np.array([r.get("start_com", [0.0, 0.0, 0.0])[:2] for r in rs])
        tgt = np.array([r["target_landing"][:2] for r in rs]) - start
        err = np.array([r["landing_error_pct"] for r in rs])
        sc = ax.scatter(tgt[:, 0], tgt[:, 1], c=err, cmap="viridis", vmin=0, vmax=vmax, s=60, zorder=3)
        # Where it actually came down, joined to its target: the error vector the colour measures.
        td = np.array([r["touchdown_com"][:2] for r in rs]) - start
        for a, b in zip(tgt, td):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.4", lw=0.8, zorder=2)
        ax.scatter(td[:, 0], td[:, 1], marker="x", color="0.2", s=14, zorder=4, label="touchdown")
        ax.legend(loc="lower left", fontsize=8)
        ax.set_title(f"{controller}: mean {err.mean():.1f} %")
        ax.set_xlabel("desired landing x (m)")
        ax.set_ylabel("desired landing y (m)")
        ax.set_aspect("equal")
        fig.colorbar(sc, ax=ax, label="landing error (% of jump distance)")
    ax = axes[-1]
    for controller in controllers:
        rs = [r for r in ok if r["controller"] == controller]
        dist = [r["jump_distance_m"] for r in rs]
        ax.scatter(dist, [r["landing_error_pct"] for r in rs], label=controller, s=25)
    ax.set_xlabel("jump distance (m)")
    ax.set_ylabel("landing error (% of jump distance)")
    ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    return _save(plt, fig, path)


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


# Fig. 6 panels, as in the paper: positions and pitch on top, their rates below.
_FIG6_PANELS: tuple[tuple[str, ...], ...] = (("com_x_m", "com_z_m", "pitch_deg"),
                                             ("vel_x_mps", "vel_z_mps", "pitch_rate_radps"))
_FIG6_ROLLOUT_COLORS = {"vboc": "#1f77b4", "open-loop": "#ff7f0e"}
_FIG6_OTHER_COLORS = ("#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")


def plot_takeoff_comparison(comparison: TakeoffComparison, path: Path, title: str | None = None) -> Path:
    """The paper's Fig. 6: a running jump's takeoff, reference vs VBOC vs open loop vs the optimisation.

    Six panels over ``comparison.window_s`` from the start of each run's takeoff (s): COM x,
    COM z (m), pitch (deg) on top; COM velocity x, z (m/s) and pitch rate (rad/s) below; world
    frame, body-frame rate (:mod:`jumpcli.comparison`). The reference is dashed, the
    optimisation's knots are dots, each rollout a solid line; a dotted line marks the plan's
    liftoff. Notes (a plan that could not be recovered) go under the panels. Written atomically.

    Raises:
        InputError: matplotlib is not installed, or the comparison holds no rollout.
    """
    from jumpcli.comparison import KIND_OPTIMIZATION, KIND_REFERENCE, KIND_ROLLOUT, QUANTITY_LABELS

    plt = require_matplotlib()
    rollouts = comparison.of_kind(KIND_ROLLOUT)
    if not rollouts:
        raise InputError(f"{comparison.motion}: no rollout to draw in the takeoff comparison")
    fig, axes = plt.subplots(len(_FIG6_PANELS), len(_FIG6_PANELS[0]), figsize=(13, 7), sharex=True)
    colors: dict[str, str] = {}
    spare = list(_FIG6_OTHER_COLORS)
    for s in rollouts:
        known = _FIG6_ROLLOUT_COLORS.get(s.controller)
        colors[s.source] = known if known and known not in colors.values() else spare.pop(0) if spare else "0.5"
    liftoffs = sorted({float(s.t_s[-1]) for s in comparison.of_kind(KIND_OPTIMIZATION)})
    for row, quantities in zip(axes, _FIG6_PANELS):
        for ax, q in zip(row, quantities):
            for s in comparison.of_kind(KIND_REFERENCE):
                ax.plot(s.t_s, s.values[q], color="0.35", ls="--", lw=1.6, label=s.label)
            for s in rollouts:
                ax.plot(s.t_s, s.values[q], color=colors[s.source], lw=1.4, label=s.label)
            for s in comparison.of_kind(KIND_OPTIMIZATION):
                ax.plot(s.t_s, s.values[q], color="k", lw=0.6, marker="o", ms=3.5, label=s.label)
            for t in liftoffs:
                ax.axvline(t, color="0.6", ls=":", lw=1.0)
            ax.set_ylabel(QUANTITY_LABELS[q])
            ax.set_xlim(0.0, comparison.window_s)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time since the start of takeoff (s)")
    axes[0][-1].legend(loc="best", fontsize=8)
    fig.suptitle(title or f"{comparison.motion}: takeoff tracking, reference vs VBOC vs open loop (Fig. 6); "
                          f"dotted: planned liftoff")
    if comparison.notes:
        fig.text(0.01, 0.005, "\n".join(comparison.notes), fontsize=7, va="bottom", ha="left", color="0.3")
        fig.tight_layout(rect=(0, 0.03 * len(comparison.notes) + 0.01, 1, 1))
    else:
        fig.tight_layout()
    return _save(plt, fig, path)
