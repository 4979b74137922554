"""Static figures (PNG) of batch results. matplotlib is an optional extra: ``pip install jumpcli[plot]``."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from jumpcli.errors import InputError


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
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
