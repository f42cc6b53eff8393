"""matplotlib figures drawn off-screen and written as PNG atomically.

The object API with the Agg canvas, never pyplot: no window, no global state, so a plot is drawn the
same in a terminal, a batch job and inside Blender. matplotlib is imported only when a figure is
made, so importing the core stays fast.
"""

from __future__ import annotations

from pathlib import Path

from .files import atomic_output_path

#: dots per inch of every figure: a 10 x 6 in figure is 1100 x 660 px
DPI = 110


def figure(width_in: float, height_in: float):
    """A ``matplotlib.figure.Figure`` of ``width_in`` x ``height_in`` inches (at :data:`DPI`), with
    the constrained layout and an Agg canvas attached (so ``savefig`` needs no backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path, *, overwrite: bool = False) -> Path:
    """Write ``fig`` as PNG at ``path`` atomically (see :func:`files.atomic_output_path`: an existing
    ``path`` is an :class:`files.OutputExistsError` unless ``overwrite``); returns ``path``."""
    with atomic_output_path(path, overwrite=overwrite) as tmp:
        fig.savefig(tmp, format="png")
    return Path(path)
