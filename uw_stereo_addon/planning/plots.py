"""Plots of a precision prediction (matplotlib, drawn off-screen with the Agg canvas: no window, no
global pyplot state, so it runs the same in a terminal, a batch job and inside Blender).

- :func:`plot_slices`: the headline length sigma and the depth sigma on two slices through the
  volume: seen from above (the x-z plane at the cameras' height) and from the side (the y-z plane
  midway between the cameras), NaN (no overlap) left white;
- :func:`plot_range`: precision against range, one line per rig and quantity (several rigs: the
  design comparison).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.figures import figure, save_figure
from .precision import VolumePrediction
from .report import headline, range_curves

LABELS = {"length_worst": "length, worst orientation", "length_mean": "length, mean orientation",
          "depth": "depth", "lateral": "lateral"}


def _label(field: str, pred: VolumePrediction) -> str:
    base = next((v for k, v in LABELS.items() if field.startswith(k)), field)
    share = "pixels + calibration" if "_total_" in field else "pixels" if "_pixels_" in field else "calibration"
    if field.startswith("length"):
        base = base.replace("length", f"{pred.length_m * 1e3:.0f} mm length")
    return f"1-sigma (mm): {base}\n{share}"


def plot_slices(pred: VolumePrediction, path, *, title: str = "", overwrite: bool = False) -> Path:
    """slices.png: 2 x 2 maps (rows: headline length sigma, depth sigma; columns: top view, side view)."""
    x, y, z = pred.grid.axes()
    fields = [headline(pred), "depth_total_mm" if "depth_total_mm" in pred.fields else "depth_pixels_mm"]
    iy = int(np.argmin(np.abs(y)))  # the cameras' height
    ix = int(np.argmin(np.abs(x - pred.centre_m[0])))  # midway between the cameras
    fig = figure(11, 8)
    axes = fig.subplots(2, 2)
    for row, field in enumerate(fields):
        values = pred.fields[field]
        finite = values[np.isfinite(values)]
        vmax = float(np.percentile(finite, 98)) if finite.size else 1.0
        for col, (img, extent, xlabel, ylabel, name) in enumerate([
                (values[:, iy, :], (z[0], z[-1], x[0], x[-1]), "range z (m)", "x (m, right)",
                 f"from above (y = {y[iy]:.2f} m)"),
                (values[ix, :, :], (z[0], z[-1], y[0], y[-1]), "range z (m)", "y (m, down)",
                 f"from the side (x = {x[ix]:.2f} m)")]):
            ax = axes[row, col]
            im = ax.imshow(img, origin="lower", extent=extent, aspect="auto", cmap="viridis", vmin=0, vmax=vmax,
                           interpolation="nearest")
            if col == 1:
                ax.invert_yaxis()  # y points down in the rig frame
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.set_title(name, fontsize=9)
        fig.colorbar(im, ax=axes[row, :], label=_label(field, pred), shrink=0.9)
    fig.suptitle(f"{title}: predicted precision, {pred.pixel_sigma:g} px per image point" if title else
                 f"predicted precision, {pred.pixel_sigma:g} px per image point")
    return save_figure(fig, path, overwrite=overwrite)


def plot_range(preds: dict, path, *, overwrite: bool = False) -> Path:
    """range.png: median precision over the overlap against range, for each rig in ``preds``
    ({name: VolumePrediction}); a second panel with the pinhole-absorbed error where computed."""
    has_pinhole = any("pinhole_error_mean_pct" in p.fields for p in preds.values())
    fig = figure(11 if has_pinhole else 7, 4.5)
    axes = np.atleast_1d(fig.subplots(1, 2 if has_pinhole else 1))
    styles = {"length_worst": "-", "length_mean": "--", "depth": ":", "lateral": "-."}
    for k, (name, pred) in enumerate(preds.items()):
        curves = range_curves(pred)
        share = "total" if "depth_total_mm" in pred.fields else "pixels"
        colour = f"C{k}"
        for quantity, style in styles.items():
            field = f"{quantity}_{share}_mm"
            axes[0].plot(curves["z_m"], curves[field], style, color=colour,
                         label=f"{name}: {LABELS[quantity]} sigma" if len(preds) > 1 or k == 0 else None)
        if "pinhole_error_mean_pct" in pred.fields:
            axes[1].plot(curves["z_m"], curves["pinhole_error_mean_pct"], "-", color=colour, label=f"{name}: mean")
            axes[1].plot(curves["z_m"], curves["pinhole_error_worst_pct"], "--", color=colour, label=f"{name}: worst")
    first = next(iter(preds.values()))
    axes[0].set_xlabel("range z (m)")
    axes[0].set_ylabel(f"1-sigma (mm), {first.length_m * 1e3:.0f} mm length")
    axes[0].set_yscale("log")
    axes[0].grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title("precision (median over the overlap at each range)", fontsize=9)
    if has_pinhole:
        axes[1].axhline(0, color="grey", linewidth=0.8)
        axes[1].set_xlabel("range z (m)")
        axes[1].set_ylabel("systematic length error (%)")
        axes[1].set_title("pinhole-absorbed calibration (median over the overlap)", fontsize=9)
        axes[1].grid(True, alpha=0.3)
        axes[1].legend(fontsize=7)
    return save_figure(fig, path, overwrite=overwrite)
