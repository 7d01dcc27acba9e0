"""Figures: matplotlib on the Agg backend (no screen needed), one PNG per thesis figure."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.layout_engine import TightLayoutEngine  # noqa: E402


#: zlib level of the PNG files (Pillow's default is 6): lossless either way; at level 1 the
#: three figures of ``drake-pio run`` take 127 ms to compress instead of 270 ms and 595 KB
#: instead of 526 KB (docs/decisions/benchmarks.md).
PNG_COMPRESS_LEVEL = 1


def new_figure(nrows: int = 1, ncols: int = 1, **kwargs):
    """A figure and its axes (``plt.subplots`` arguments); default size 8 x 2.6 per row inches."""
    kwargs.setdefault("figsize", (8.0, 2.6 * nrows + 0.6))
    kwargs.setdefault("squeeze", False)
    fig, axes = plt.subplots(nrows, ncols, **kwargs)
    return fig, axes


def save_figure(fig, out_dir, stem: str) -> Path:
    """Lay ``fig`` out (tight layout), save it as ``out_dir/stem.png`` (folders made as
    needed), close it, return the path.

    The one layout pass of every figure, so callers do not lay their figures out themselves.
    It runs matplotlib's ``TightLayoutEngine`` once without leaving an engine on the figure:
    ``fig.tight_layout()`` leaves a placeholder engine, and ``savefig`` then draws a figure
    with an engine twice (once to lay it out, once to render it).  The pixels are the same,
    and a figure of the beam costs 10.6 % fewer instructions (docs/decisions/benchmarks.md).
    The PNG is written with zlib level 1 (:data:`PNG_COMPRESS_LEVEL`): the same pixels as the
    default level 6 in half the time, files about 13 % larger.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.png"
    TightLayoutEngine(rect=None).execute(fig)
    fig.savefig(path, dpi=110, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    plt.close(fig)
    return path
