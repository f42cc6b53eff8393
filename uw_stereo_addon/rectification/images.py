"""Corrected and rectified images of a stereo set, written beside their maps and residual figures.

:class:`StereoMaps` holds one ``cv2.remap`` map per camera (correction and rectification composed,
fixed-point, built once); :func:`correct_set` writes, into an output folder that must not be an
input folder:

- ``left/<name>.png``, ``right/<name>.png``: the rectified images (PNG, lossless, the input's
  channels and bit depth), written atomically, existing files only replaced when asked;
- ``rectification.json``: the rig and both virtual views (:func:`correction.rectification_from_dict`
  rebuilds the exact maps: any rectified pixel maps back to its original pixel);
- ``residuals.png``: the residual map of each camera (worst misplacement over the distance range, px,
  with a colour bar; :func:`residual_picture`);
- ``preview.png``: the first rectified pair side by side with horizontal epipolar lines (a
  matplotlib figure, :func:`epipolar_preview`);
- ``correction.json``: residual statistics and the list of images written.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..geometry.rig import StereoRig
from ..imaging.imagesets import StereoSet, load_image, output_stems
from ..io.figures import figure, save_figure
from ..io.files import atomic_output_path, atomic_write_text, prepare_output_folder
from .correction import MAP_GRID_PX, CorrectionError, Rectification, rectify, residual_map


class StereoMaps:
    """Both cameras' remap tables for ``rectification`` (fixed-point CV_16SC2 + interpolation
    table, what cv2.remap runs fastest with; OpenCV's own bilinear remap quantises positions to
    1/32 px whatever the map type)."""

    def __init__(self, rectification: Rectification, *, grid_px: int = MAP_GRID_PX):
        import cv2

        self.rectification = rectification
        self._maps = {}
        for side in ("left", "right"):
            mx, my = rectification.view(side).maps(grid_px=grid_px)
            self._maps[side] = cv2.convertMaps(mx, my, cv2.CV_16SC2)

    def fixed_point(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """The cached cv2.remap tables of ``side`` (CV_16SC2 positions, CV_16UC1 interpolation)."""
        return self._maps[side]

    def remap(self, side: str, image: np.ndarray) -> np.ndarray:
        """The rectified image of ``side`` from its original ``image`` (bilinear, black outside)."""
        import cv2

        size = self.rectification.view(side).camera.image_size
        if (image.shape[1], image.shape[0]) != tuple(size):
            raise CorrectionError(f"{side} image is {image.shape[1]}x{image.shape[0]} px, the calibration is for "
                                  f"{size[0]}x{size[1]} px: use images from the calibrated cameras at that resolution")
        m1, m2 = self.fixed_point(side)
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def write_image(path, image: np.ndarray, *, overwrite: bool = False) -> Path:
    """Write ``image`` as PNG at ``path`` atomically (see files.atomic_output_path)."""
    import cv2

    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise CorrectionError(f"{path}: OpenCV could not encode the image as PNG")
    with atomic_output_path(path, overwrite=overwrite) as tmp:
        data.tofile(str(tmp))
    return Path(path)


#: spacing (px) of the preview's epipolar lines: the smallest of these giving at most 24 lines
PREVIEW_STEPS_PX = (10, 20, 25, 50, 100, 200, 250, 500, 1000)


def preview_step_px(height_px: int, max_lines: int = 24) -> int:
    """The spacing (px) of the preview's epipolar lines for images ``height_px`` tall."""
    return next((s for s in PREVIEW_STEPS_PX if height_px / s <= max_lines), PREVIEW_STEPS_PX[-1])


def _display(image: np.ndarray) -> tuple[np.ndarray, str | None]:
    """(image for ``imshow`` with values in 0..1, the colour map: "gray" for one channel, None for
    RGB); OpenCV's BGR(A) becomes RGB, any bit depth is scaled by its own maximum."""
    scale = 255.0 if image.dtype == np.uint8 else max(float(image.max()), 1.0)
    shown = image.astype(np.float32) / scale
    if shown.ndim == 3 and shown.shape[2] == 1:
        shown = shown[..., 0]
    if shown.ndim == 2:
        return shown, "gray"
    return shown[..., 2::-1][..., :3], None


def epipolar_preview(left: np.ndarray, right: np.ndarray, path, *, every_px: int | None = None,
                     overwrite: bool = False) -> Path:
    """Write preview.png at ``path``: the rectified pair (OpenCV images, any channels and bit depth)
    side by side, titled "left (rectified)" / "right (rectified)", axes in rectified px (origin at the
    top-left, y down), with horizontal epipolar lines every ``every_px`` px (default
    :func:`preview_step_px`) across both and a legend naming the spacing. After rectification a
    point lies on the same row in both images. Written atomically (an existing ``path`` is refused
    unless ``overwrite``); returns ``path``."""
    h, w = left.shape[:2]
    step = every_px or preview_step_px(h)
    fig = figure(11.0, 5.5 * h / w + 1.3)
    axes = fig.subplots(1, 2, sharey=True)
    rows = np.arange(step, h, step)
    for ax, image, side in zip(axes, (left, right), ("left", "right")):
        shown, cmap = _display(image)
        ax.imshow(shown, cmap=cmap, vmin=0.0, vmax=1.0, extent=(-0.5, w - 0.5, h - 0.5, -0.5),
                  interpolation="antialiased")
        for k, y in enumerate(rows):
            ax.axhline(y, color="#00e060", linewidth=0.7, alpha=0.9,
                       label=f"epipolar lines, every {step} px" if k == 0 else None)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_xlabel("x (px)")
        ax.set_title(f"{side} (rectified)", fontsize=10)
    axes[0].set_ylabel("y (px, down)")
    if len(rows):
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", fontsize=9, frameon=False)
    fig.suptitle("rectified pair: a point lies on the same row in both images", fontsize=10)
    return save_figure(fig, path, overwrite=overwrite)


def residual_picture(maps: dict, image_size, path, *, scale_px: float | None = None, depth_range_m=None,
                     overwrite: bool = False) -> Path:
    """Write residuals.png at ``path``: one panel per camera of the residual maps {side: (gh, gw) px}
    (the worst misplacement, px, over the distance range, on a grid of the original image), axes in
    image px (origin top-left, y down), one colour scale 0 .. ``scale_px`` (default the largest
    residual) with a labelled colour bar; max, mean and 95th percentile (px) in each panel's title,
    grey where no ray reaches the water; ``depth_range_m`` (near, far) m, when given, is named in the
    colour bar's label. Written atomically (an existing ``path`` is refused unless
    ``overwrite``); returns ``path``."""
    w, h = image_size
    top = scale_px or max(float(np.nanmax(m)) for m in maps.values())
    fig = figure(5.2 * len(maps) + 1.2, 4.4 * h / w + 1.0)
    axes = np.atleast_1d(fig.subplots(1, len(maps)))
    for ax, (side, m) in zip(axes, maps.items()):
        image = ax.imshow(m, extent=(0, w, h, 0), origin="upper", cmap=_viridis_grey(), vmin=0, vmax=max(top, 1e-12),
                          interpolation="nearest")
        ax.set_xlabel("x (px)")
        ax.set_ylabel("y (px, down)")
        ax.set_title(f"{side}: max {np.nanmax(m):.2f} px, mean {np.nanmean(m):.2f} px, "
                     f"95% {np.nanpercentile(m, 95):.2f} px", fontsize=9)
    over = "the range" if depth_range_m is None else f"{depth_range_m[0]:g}-{depth_range_m[1]:g} m"
    fig.colorbar(image, ax=list(axes), shrink=0.9, label=f"worst misplacement over {over} (px)")
    fig.suptitle("correction residual (grey: no ray in the water)", fontsize=10)
    return save_figure(fig, path, overwrite=overwrite)


def _viridis_grey():
    from matplotlib import colormaps

    cmap = colormaps["viridis"].copy()
    cmap.set_bad("0.75")
    return cmap


def residual_stats(rectification: Rectification) -> dict:
    """{side: (map (gh, gw), {"max_px", "p95_px", "median_px"})} over the rectification's range."""
    out = {}
    for side in ("left", "right"):
        m = residual_map(rectification.view(side), rectification.depth_range_m)
        out[side] = (m, {"max_px": float(np.nanmax(m)), "p95_px": float(np.nanpercentile(m, 95)),
                         "median_px": float(np.nanmedian(m))})
    return out


def _check_output_folder(out: Path, stereo_set: StereoSet) -> None:
    inputs = {p.parent.resolve() for p in stereo_set.left_paths + stereo_set.right_paths}
    for side in ("left", "right"):
        if (out / side).resolve() in inputs or out.resolve() in inputs:
            raise CorrectionError(f"{out}: holds the input images; choose another output folder (originals are "
                                  f"never written over)")


def correct_set(rig: StereoRig, stereo_set: StereoSet, out, *, depth_range_m, centre: str = "best-fit",
                alpha: float = 0.0, overwrite: bool = False, progress=None, should_stop=None) -> dict:
    """Write the rectified images of every pair of ``stereo_set`` and the files listed in the module
    docstring into ``out``; returns the summary written to ``correction.json``.

    :param progress: called as progress(done, total, name) after each pair (e.g. to print).
    :param should_stop: called before each pair; True stops (the pairs written so far stay, the
        summary lists them, ``"cancelled": true``).
    """
    if tuple(stereo_set.image_size) != tuple(rig.left.image_size) or tuple(stereo_set.image_size) != tuple(rig.right.image_size):
        w, h = stereo_set.image_size
        raise CorrectionError(f"the images are {w}x{h} px, the calibration is for {rig.left.image_size[0]}x"
                              f"{rig.left.image_size[1]} px: use images from the calibrated cameras at that resolution")
    out = Path(out)
    _check_output_folder(out, stereo_set)
    stems = output_stems(stereo_set)  # before any work: two pairs must not write one file
    for side in ("left", "right"):  # and an --out that is a file or cannot be written into
        prepare_output_folder(out / side)
    t0 = time.perf_counter()
    rectification = rectify(rig, depth_range_m, centre=centre, alpha=alpha)
    maps = StereoMaps(rectification)
    t_maps = time.perf_counter() - t0
    stats = residual_stats(rectification)
    targets = [(out / side / (stem + ".png")) for stem in stems for side in ("left", "right")]
    if not overwrite:
        existing = [p for p in targets + [out / f for f in ("rectification.json", "correction.json", "residuals.png",
                                                             "preview.png")] if p.exists()]
        if existing:
            raise CorrectionError(f"{out}: {len(existing)} output file(s) exist already (e.g. {existing[0].name}); "
                                  f"choose another folder or allow overwriting")
    atomic_write_text(out / "rectification.json", json.dumps(rectification.to_dict(), indent=1), overwrite=overwrite)
    residual_picture({s: stats[s][0] for s in stats}, stereo_set.image_size, out / "residuals.png",
                     depth_range_m=rectification.depth_range_m, overwrite=overwrite)
    written, cancelled = [], False
    for k, name in enumerate(stereo_set.names):
        if should_stop is not None and should_stop():
            cancelled = True
            break
        pair = {}
        for side, path in (("left", stereo_set.left_paths[k]), ("right", stereo_set.right_paths[k])):
            pair[side] = maps.remap(side, load_image(path))
            write_image(out / side / (stems[k] + ".png"), pair[side], overwrite=overwrite)
        if k == 0:
            epipolar_preview(pair["left"], pair["right"], out / "preview.png", overwrite=overwrite)
        written.append(stems[k] + ".png")
        if progress is not None:
            progress(k + 1, len(stereo_set), name)
    summary = {"schema_version": 1, "kind": "uw_stereo.correction", "pairs_written": written,
               "cancelled": cancelled, "centre": centre, "depth_range_m": list(rectification.depth_range_m),
               "reference_depth_m": rectification.left.reference_depth_m,
               "residual_px": {side: stats[side][1] for side in stats}, "maps_seconds": t_maps}
    atomic_write_text(out / "correction.json", json.dumps(summary, indent=1), overwrite=overwrite)
    return summary
