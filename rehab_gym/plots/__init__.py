"""Figures (matplotlib, headless). Imported only when a plot is asked for."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure

from rehab_gym.io_utils import atomic_write_bytes


def save_figure(fig: Figure, path: Path) -> None:
    """Write ``fig`` to ``path`` atomically (parent folders created) and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    try:
        fig.savefig(
            buf, format=path.suffix.lstrip(".").lower() or "png", dpi=110, bbox_inches="tight"
        )
    finally:
        plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
