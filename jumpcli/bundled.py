"""Where the bundled motions and sweeps are. Nothing beyond pathlib is imported: the CLI's help lists the
sweeps without importing the planning stage."""

from __future__ import annotations

from pathlib import Path

__all__ = ["bundled_motions_dir", "bundled_sweeps"]


def bundled_motions_dir() -> Path:
    """The folder of bundled motions (``motions/`` at the repository top, packaged as jumpcli/motions)."""
    here = Path(__file__).resolve().parent
    packaged = here / "motions"
    return packaged if packaged.is_dir() else here.parent / "motions"


def bundled_sweeps() -> dict[str, Path]:
    """Bundled sweep files (``motions/sweeps/*.yaml``) by name."""
    return {p.stem: p for p in sorted((bundled_motions_dir() / "sweeps").glob("*.yaml"))}
