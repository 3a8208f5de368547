"""Writing matplotlib figures to files: one back-end choice, one save routine.

matplotlib is imported only when a figure is made, so commands that write no plots (and the
CAN nodes) do not pay its import.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

DPI = 110


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the file-only Agg back-end (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(
    fig: Any, path: Path, rect: tuple[float, float, float, float] | None = None
) -> Path:
    """Lay out ``fig`` (within ``rect`` if given), write it to ``path`` as PNG, close it."""
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=DPI)
    pyplot().close(fig)
    return path
