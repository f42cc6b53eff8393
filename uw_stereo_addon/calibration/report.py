"""Calibration report: the statistics users compare (JSON + markdown) and two pictures per camera.

- per view reprojection error mean / sigma / max, px ([2] Table IV), per camera;
- every estimated parameter +- its standard deviation;
- baseline (a) (pinhole fitted underwater): its RMS and water/air focal ratio ([2] Table II);
- board reconstruction error ([2] Table V): each view's points triangulated with the calibrated
  rig, rigidly aligned to the known board, mean / max / min / sigma of the distances, mm, for the
  refractive rig and the baselines;
- ``coverage_<side>.png`` (:func:`plot_coverage`): where the detected points lie in each image, per
  view, and how many fall in each cell of a coarse grid ([2]: poor coverage spoils a calibration);
- ``residuals_<side>.png`` (:func:`plot_residuals`): the reprojection residuals as arrows (x 200,
  with a scale arrow in px), their histogram and their mean / sigma / max per view;
- ``report.html`` (:func:`write_html_report`): report.md's tables and warnings with the four pictures
  embedded, one self-contained file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import CalibrationError
from ..geometry.rig import StereoRig
from ..io.figures import figure, save_figure
from ..io.files import atomic_write_text
from ..io.html import Picture, Warnings, markdown_blocks, write_html
from ..reconstruction.triangulation import triangulate_midpoint


def residuals(rig: StereoRig, views) -> tuple[list, list]:
    """Per view, the left and right reprojection residuals (N, 2) px (detected minus projected),
    with the board pose re-estimated for this rig from the triangulated points, so that any rig
    (refractive or a baseline) can be compared on the same views."""
    out_l, out_r = [], []
    for view in views:
        X, _ = triangulate_midpoint(rig, view.left, view.right)
        R, t = _rigid_fit(view.object_points, X)
        Xb = view.object_points @ R.T + t
        out_l.append(view.left - rig.left.project(Xb).pixels)
        out_r.append(view.right - rig.right.project(rig.right_from_left(Xb)).pixels)
    return out_l, out_r


def reprojection_table(views, res_left, res_right) -> list[dict]:
    """Per view and camera: mean, sigma and max of the reprojection distance (px), from
    :func:`residuals`."""
    rows = []
    for view, rl, rr in zip(views, res_left, res_right):
        row = {"view": view.name}
        for side, r in (("left", rl), ("right", rr)):
            e = np.linalg.norm(r, axis=1)
            row[side] = {"mean_px": float(np.nanmean(e)), "sigma_px": float(np.nanstd(e)),
                         "max_px": float(np.nanmax(e))}
        rows.append(row)
    return rows


def _rigid_fit(A: np.ndarray, B: np.ndarray):
    """R, t minimising |R A + t - B| (Kabsch), points (N, 3)."""
    ok = np.all(np.isfinite(B), axis=1)
    if ok.sum() < 3:
        raise CalibrationError("a view could not be triangulated (fewer than 3 points): the rig does not fit it")
    a, b = A[ok], B[ok]
    ca, cb = a.mean(0), b.mean(0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cb - R @ ca


def board_reconstruction(rig: StereoRig, views) -> dict:
    """[2] Table V: distances (mm) between the known board points and the triangulated ones
    after a rigid alignment per view: mean, max, min, sigma, and the board scale error (%)."""
    errors, scale = [], []
    for view in views:
        X, _ = triangulate_midpoint(rig, view.left, view.right)
        R, t = _rigid_fit(view.object_points, X)
        errors.append(np.linalg.norm(view.object_points @ R.T + t - X, axis=1))
        known = np.linalg.norm(view.object_points - view.object_points.mean(0), axis=1).mean()
        found = np.linalg.norm(X - X.mean(0), axis=1).mean()
        scale.append((found / known - 1.0) * 100)
    e = np.concatenate(errors) * 1e3
    return {"mean_mm": float(e.mean()), "max_mm": float(e.max()), "min_mm": float(e.min()),
            "sigma_mm": float(e.std()), "scale_error_mean_pct": float(np.mean(scale)),
            "scale_error_max_pct": float(np.max(np.abs(scale)))}


#: residual arrows are drawn this many times longer than the residual (image px per px)
RESIDUAL_GAIN = 200.0
#: a legend names each view up to this many views; more get a colour bar of the view index
LEGEND_VIEWS = 10
#: the coverage heat map's cells across the image width (rows follow the image's aspect)
COVERAGE_CELLS = 8


def _view_colours(n: int):
    """One colour per view: tab10 up to :data:`LEGEND_VIEWS` views, else viridis by view index."""
    from matplotlib import colormaps

    if n <= LEGEND_VIEWS:
        return [colormaps["tab10"](k % 10) for k in range(n)]
    return [colormaps["viridis"](k / max(n - 1, 1)) for k in range(n)]


def _image_axes(ax, image_size, title: str) -> None:
    """Axes in image px, origin top-left, y down, to the image's aspect."""
    w, h = image_size
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px, down)")
    ax.set_title(title, fontsize=9)


def _view_key(fig, ax, names, colours) -> None:
    """A legend of the views (few) or a colour bar of the view index (many)."""
    if len(names) <= LEGEND_VIEWS:
        handles = [ax.scatter([], [], s=12, color=c, label=name) for name, c in zip(names, colours)]
        ax.legend(handles=handles, title="view", fontsize=7, title_fontsize=8, loc="upper left",
                  bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    else:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        fig.colorbar(ScalarMappable(Normalize(0, len(names) - 1), "viridis"), ax=ax, shrink=0.8, pad=0.02,
                     label=f"view index ({names[0]} .. {names[-1]})")


def plot_coverage(image_size, points_by_view, path, *, names=None, title: str = "",
                  overwrite: bool = False) -> Path:
    """coverage_<side>.png: where the detected points lie in the image.

    Left: the points (px, origin top-left, y down) coloured per view, with a legend of the views
    (or a colour bar of the view index beyond :data:`LEGEND_VIEWS` views). Right: the number of points
    in each cell of a coarse grid over the image (:data:`COVERAGE_CELLS` across); empty cells white.

    :param image_size: (width, height) px.
    :param points_by_view: one (N, 2) px array per view.
    :param names: the views' names (default "0", "1", ...).
    """
    from numpy import ma

    w, h = image_size
    names = list(names) if names is not None else [str(k) for k in range(len(points_by_view))]
    colours = _view_colours(len(points_by_view))
    fig = figure(12, 4.6 * h / w + 0.8)
    ax, heat = fig.subplots(1, 2)
    for pts, c in zip(points_by_view, colours):
        ax.scatter(pts[:, 0], pts[:, 1], s=4, color=c, linewidths=0)
    n_points = sum(len(p) for p in points_by_view)
    _image_axes(ax, image_size, f"{n_points} points in {len(points_by_view)} views")
    _view_key(fig, ax, names, colours)
    nx, ny = COVERAGE_CELLS, max(1, round(COVERAGE_CELLS * h / w))
    allpts = np.concatenate([p for p in points_by_view if len(p)] or [np.zeros((0, 2))])
    counts, _, _ = np.histogram2d(allpts[:, 1], allpts[:, 0], bins=(ny, nx), range=((0, h), (0, w)))
    empty = int((counts == 0).sum())
    im = heat.imshow(ma.masked_equal(counts, 0), extent=(0, w, h, 0), origin="upper", cmap="viridis",
                     interpolation="nearest", vmin=0)
    _image_axes(heat, image_size, f"points per cell ({w / nx:.0f} x {h / ny:.0f} px): {empty} of {nx * ny} "
                                  f"cells empty (white)")
    fig.colorbar(im, ax=heat, shrink=0.8, label="points per cell")
    fig.suptitle(f"{title}: coverage of the image by the detected points" if title else
                 "coverage of the image by the detected points")
    return save_figure(fig, path, overwrite=overwrite)


def _nice_length(value: float) -> float:
    """1, 2 or 5 times a power of ten, the largest not above ``value`` (> 0)."""
    base = 10.0 ** np.floor(np.log10(value))
    return float(max(m * base for m in (1, 2, 5) if m * base <= value * (1 + 1e-9)))


def plot_residuals(image_size, points_by_view, residuals_by_view, path, *, names=None, title: str = "",
                   gain: float = RESIDUAL_GAIN, overwrite: bool = False) -> Path:
    """residuals_<side>.png: the reprojection residuals (detected minus projected, px).

    Left: an arrow at each detected point (axes in image px, y down), ``gain`` times the residual,
    coloured per view, with a scale arrow of a round length in px; the RMS in the title. Right, top:
    the histogram of the residual magnitudes (px) with their RMS and 95th percentile; bottom: per view,
    the mean residual magnitude (px) with its standard deviation as an error bar and its maximum.

    :param image_size: (width, height) px.
    :param points_by_view: one (N, 2) px array per view (where the arrows start).
    :param residuals_by_view: one (N, 2) px array per view, as :func:`residuals` returns.
    :param names: the views' names (default "0", "1", ...).
    """
    names = list(names) if names is not None else [str(k) for k in range(len(points_by_view))]
    colours = _view_colours(len(points_by_view))
    w, h = image_size
    fig = figure(12, max(5.0, 6.2 * h / w + 0.8))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.7, 1))
    ax = fig.add_subplot(grid[:, 0])
    hist, bars = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
    magnitudes = []
    quiver = None
    for pts, res, c in zip(points_by_view, residuals_by_view, colours):
        ok = np.all(np.isfinite(res), axis=1) & np.all(np.isfinite(pts), axis=1)
        magnitudes.append(np.linalg.norm(res[ok], axis=1))
        if ok.any():
            quiver = ax.quiver(pts[ok, 0], pts[ok, 1], res[ok, 0], res[ok, 1], color=c, angles="xy",
                               scale_units="xy", scale=1.0 / gain, width=0.002)
    e = np.concatenate(magnitudes) if magnitudes else np.zeros(0)
    rms = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
    _image_axes(ax, image_size, f"residual arrows x{gain:g} (detected minus projected): RMS {rms:.3f} px, "
                                f"{e.size} points")
    if quiver is not None and e.size and np.max(e) > 0:
        key = _nice_length(float(np.percentile(e, 99)) or float(np.max(e)))
        ax.quiverkey(quiver, 0.02, -0.09, key, f"{key:g} px residual (drawn {key * gain:g} px)", labelpos="E",
                     coordinates="axes", color="black", fontproperties={"size": 8})
    if len(names) > LEGEND_VIEWS:
        _view_key(fig, ax, names, colours)
    if e.size:
        hist.hist(e, bins=30, color="0.55")
        hist.axvline(rms, color="C3", label=f"RMS {rms:.3f} px")
        hist.axvline(float(np.percentile(e, 95)), color="C0", linestyle="--",
                     label=f"95% {np.percentile(e, 95):.3f} px")
        hist.legend(fontsize=7)
    hist.set_xlabel("residual magnitude (px)")
    hist.set_ylabel("points")
    hist.set_title("all views", fontsize=9)
    k = np.arange(len(names))
    means = [float(m.mean()) if m.size else np.nan for m in magnitudes]
    sigmas = [float(m.std()) if m.size else np.nan for m in magnitudes]
    maxima = [float(m.max()) if m.size else np.nan for m in magnitudes]
    bars.bar(k, means, yerr=sigmas, color=colours, capsize=2, label="mean ± sigma")
    bars.scatter(k, maxima, marker="v", color="black", s=14, label="max", zorder=3)
    bars.set_xticks(k, names if len(names) <= 20 else [str(i) for i in k], rotation=90 if len(names) > 4 else 0,
                    fontsize=7)
    bars.set_xlabel("view" if len(names) <= 20 else "view index")
    bars.set_ylabel("residual magnitude (px)")
    bars.set_title("per view", fontsize=9)
    bars.legend(fontsize=7)
    fig.suptitle(f"{title}: reprojection residuals" if title else "reprojection residuals")
    return save_figure(fig, path, overwrite=overwrite)


def write_report(out_dir, *, refractive, air, baseline, views, image_size, facts, statuses=None,
                 selfcal=None, overwrite: bool = False) -> dict:
    """Write report.json, report.md, coverage_*.png, residuals_*.png and report.html into ``out_dir``; returns
    the report dict. ``refractive``: RefractiveCalibration; ``air``: AirCalibration; ``baseline``:
    PinholeBaseline or None (fewer than 3 views); ``views``: the underwater stereo views;
    ``statuses``: {set name: [ImageStatus, ...]}, the detection status of every image; ``selfcal``:
    SelfCalibration (baseline (c)) or None."""
    out = Path(out_dir)
    res_l, res_r = residuals(refractive.rig, views)
    rigs = {"refractive": refractive.rig, "in air unchanged (b)": air.rig()}
    if baseline is not None:
        rigs["pinhole underwater (a)"] = baseline.rig
    if selfcal is not None:
        rigs["self-calibration (c)"] = selfcal.rig
    report = {
        "schema_version": 1,
        "kind": "uw_stereo.calibration_report",
        "in_air": {"rms_px": {"left": air.rms_left_px, "right": air.rms_right_px, "stereo": air.rms_stereo_px},
                   "baseline_mm": air.baseline_m * 1e3, "sigma_left": air.std_left, "sigma_right": air.std_right},
        "underwater": {"rms_px": refractive.rms_px, "iterations": refractive.iterations,
                       "parameters": {k: {"value": v, "sigma": s} for k, (v, s) in refractive.parameters.items()},
                       "correlations": {f"{a} / {b}": c for (a, b), c in refractive.correlations.items()},
                       "warnings": list(refractive.warnings),
                       "in_air_views": refractive.in_air_text(),
                       "housings": [line.strip() for line in refractive.housing_lines()],
                       "housing_facts": [vars(f) for f in facts]},
        "baseline_pinhole": None if baseline is None else {
            "rms_px": {"left": baseline.rms_left_px, "right": baseline.rms_right_px, "stereo": baseline.rms_stereo_px},
            "water_air_focal_ratio": list(baseline.focal_ratio)},
        "baseline_selfcal": None if selfcal is None else {
            "rms_px": selfcal.rms_px, "pairs_used": selfcal.pairs_used, "points": selfcal.points,
            "parameters": selfcal.parameters, "baseline_mm": selfcal.rig.baseline_m * 1e3},
        "per_view": reprojection_table(views, res_l, res_r),
        "board_reconstruction": {name: board_reconstruction(rig, views) for name, rig in rigs.items()},
        "detections": {name: [vars(s) for s in items] for name, items in (statuses or {}).items()},
    }
    atomic_write_text(out / "report.json", json.dumps(report, indent=1, allow_nan=False) + "\n", overwrite=overwrite)
    atomic_write_text(out / "report.md", _markdown(report), overwrite=overwrite)
    names = [v.name for v in views]
    for side, res in (("left", res_l), ("right", res_r)):
        pts = [getattr(v, side) for v in views]
        plot_coverage(image_size, pts, out / f"coverage_{side}.png", names=names, title=f"{side} camera",
                      overwrite=overwrite)
        plot_residuals(image_size, pts, res, out / f"residuals_{side}.png", names=names, title=f"{side} camera",
                       overwrite=overwrite)
    write_html_report(out, report, overwrite=overwrite)
    return report


#: the calibration report's pictures, in the order report.html shows them
PICTURES = ("coverage_left.png", "coverage_right.png", "residuals_left.png", "residuals_right.png")


def picture_blocks(folder) -> list:
    """:class:`Picture` blocks of the calibration pictures (:data:`PICTURES`) found in ``folder``."""
    folder = Path(folder)
    return [Picture(folder / name, name[:-4].replace("_", ", ") + " camera") for name in PICTURES
            if (folder / name).is_file()]


def write_html_report(out_dir, report: dict, *, overwrite: bool = False) -> Path:
    """report.html in ``out_dir``: report.md's text and tables, the warnings highlighted, and the
    pictures written beside it embedded."""
    out = Path(out_dir)
    blocks = [b for b in markdown_blocks(_markdown(report)) if not isinstance(b, Warnings)]
    sections = [("Warnings", [Warnings(report["underwater"]["warnings"])])] if report["underwater"]["warnings"] else []
    sections += [("Results", blocks), ("Pictures", picture_blocks(out))]
    return write_html(out / "report.html", "Calibration report", sections, overwrite=overwrite)


def _markdown(r: dict) -> str:
    lines = ["# Calibration report", "",
             (f"In air: RMS left {r['in_air']['rms_px']['left']:.3f} px, right {r['in_air']['rms_px']['right']:.3f} px, "
             f"stereo {r['in_air']['rms_px']['stereo']:.3f} px; baseline {r['in_air']['baseline_mm']:.2f} mm."), "",
             (f"Underwater (refractive): RMS {r['underwater']['rms_px']:.3f} px after "
             f"{r['underwater']['iterations']} iterations. In-air views: "
             f"{r['underwater'].get('in_air_views', 'without housings')} (as the user said)."), "",
             *(f"- {line}" for line in r["underwater"].get("housings", [])), "",
             "| parameter | value | sigma |", "|---|---:|---:|"]
    for name, p in r["underwater"]["parameters"].items():
        v, s = p["value"], p["sigma"]
        if isinstance(v, list):
            lines.append(f"| {name} | {', '.join(f'{x:.5f}' for x in v)} | |")
        elif name.endswith("_m"):
            lines.append(f"| {name[:-2]} (mm) | {v * 1e3:.2f} | {s * 1e3:.2f} |")
        else:
            lines.append(f"| {name} | {v:.4f} | {s:.4f} |")
    if r["baseline_pinhole"] is not None:
        ratio = r["baseline_pinhole"]["water_air_focal_ratio"]
        lines += ["", (f"Baseline (a), pinhole fitted underwater: RMS stereo "
                      f"{r['baseline_pinhole']['rms_px']['stereo']:.3f} px, water/air focal ratio {ratio[0]:.4f} "
                      f"(left), {ratio[1]:.4f} (right).")]
    if r.get("baseline_selfcal") is not None:
        c = r["baseline_selfcal"]
        lines += ["", (f"Baseline (c), self-calibration from scene features with the known baseline "
                      f"{c['baseline_mm']:.1f} mm: {c['pairs_used']} pairs, {c['points']} scene points, RMS "
                      f"{c['rms_px']:.3f} px; f {c['parameters']['left.f']:.1f} / {c['parameters']['right.f']:.1f} px, "
                      f"k1 {c['parameters']['left.k1']:.4f} / {c['parameters']['right.k1']:.4f} (left / right).")]
    lines += ["",
              "Board reconstruction (known vs triangulated points, after a rigid fit per view):", "",
              "| calibration | mean (mm) | max (mm) | min (mm) | sigma (mm) | scale error mean / max (%) |",
              "|---|---:|---:|---:|---:|---:|"]
    for name, b in r["board_reconstruction"].items():
        lines.append(f"| {name} | {b['mean_mm']:.3f} | {b['max_mm']:.3f} | {b['min_mm']:.3f} | {b['sigma_mm']:.3f} "
                     f"| {b['scale_error_mean_pct']:.3f} / {b['scale_error_max_pct']:.3f} |")
    lines += ["", "Per view reprojection error (px), refractive rig:", "",
              "| view | left mean | left sigma | left max | right mean | right sigma | right max |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for row in r["per_view"]:
        a, b = row["left"], row["right"]
        lines.append(f"| {row['view']} | {a['mean_px']:.3f} | {a['sigma_px']:.3f} | {a['max_px']:.3f} "
                     f"| {b['mean_px']:.3f} | {b['sigma_px']:.3f} | {b['max_px']:.3f} |")
    if r["underwater"]["warnings"]:
        lines += ["", "Warnings:", ""] + [f"- {w}" for w in r["underwater"]["warnings"]]
    return "\n".join(lines) + "\n"
