"""Measurement accuracy and honesty of the reported sigma (issue 6's acceptance).

Uses the renders and the joint calibrations of benchmarks/calibration_accuracy.py (run it first with
the same --work): for each housing, the rig calibrated from the renders (with its parameter
covariance) measures

- the 500 mm scale bar in every rendered pose (0.8-3.5 m): its ends clicked 1 px off and refined
  onto their saddle points (measurement.refine_saddle) in the ORIGINAL images, triangulated
  exactly; the error against 500 mm, the reported sigma (clicks at ``--bar-sigma`` px, by default
  the refined ends' own RMS offset from their exact projections, plus the calibration covariance),
  and the spread of the standardised errors error / sigma (near 1 when the sigma is honest);
- specimen heights (O'Byrne et al. 2016's plate: cones 25 mm, domes 25 / 35 / 40 mm) on the rendered plate
  (10 poses at 0.6-1.5 m, the set ``<housing>_specimens``): the top and up to 8 plate points around
  each specimen "clicked" at their exact projections through the TRUE rig plus Gaussian click noise
  (``--click-sigma``), the height of the top above the plane through the plate points, as clicked
  and refined by photometric.refine_height (the main job's 'top' and 'plane' modes).

    python benchmarks/measurement.py --work /tmp/uw_bench

Writes benchmarks/results/measurement.{md,json}.
"""

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402
from calibration_accuracy import HOUSINGS, bar_ends  # noqa: E402

from uw_stereo_addon.geometry.poses import Pose  # noqa: E402
from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.imaging.imagesets import load_grey  # noqa: E402
from uw_stereo_addon.imaging.specimens import Specimens  # noqa: E402
from uw_stereo_addon.measurement.measures import measure_height, measure_polyline  # noqa: E402
from uw_stereo_addon.measurement.photometric import refine_height  # noqa: E402
from uw_stereo_addon.project.config import DEFAULT_PIXEL_SIGMA_PX  # noqa: E402

BINS_M = ((0.8, 1.5), (1.5, 2.5), (2.5, 3.6))


def bar(work: Path, housing: str, rig: StereoRig, pixel_sigma: float | None) -> dict:
    depths, ends = bar_ends(work / f"{housing}_bar")
    lefts, rights = ends["clicked"]
    # the click noise: given, or that of the refined clicks against the exact projections (what a
    # user would find by clicking targets of known position, e.g. the calibration board's corners)
    offsets = np.concatenate([(lefts - ends["exact"][0]).ravel(), (rights - ends["exact"][1]).ravel()])
    pixel_sigma = pixel_sigma or float(np.sqrt(np.mean(offsets**2)))
    rows = []
    for depth, l, r in zip(depths, lefts, rights):
        m = measure_polyline(rig, l, r, pixel_sigma=pixel_sigma)
        rows.append((depth, (m.length_m - 0.5) * 1e3, m.sigma_m * 1e3, (m.sigma_calibration_m or 0.0) * 1e3))
    d, err, sig, sig_cal = (np.array(v) for v in zip(*sorted(rows)))
    z = err / sig
    return {"pixel_sigma_px": pixel_sigma, "depth_m": d.tolist(), "error_mm": err.tolist(), "sigma_mm": sig.tolist(),
            "sigma_calibration_mm": sig_cal.tolist(), "z": z.tolist(),
            "mean_abs_pct": float(np.mean(np.abs(err)) / 5), "max_abs_pct": float(np.max(np.abs(err)) / 5),
            "z_spread": float(np.sqrt(np.mean(z**2))),
            "bins": {f"{a:g}-{b:g} m": [float(np.mean(np.abs(err[(d >= a) & (d < b)])) / 5),
                                        float(np.max(np.abs(err[(d >= a) & (d < b)])) / 5),
                                        float(np.mean(sig[(d >= a) & (d < b)]) / 5)]
                     for a, b in BINS_M if np.any((d >= a) & (d < b))}}


def specimens(work: Path, housing: str, truth: StereoRig, rig: StereoRig, click_sigma: float,
              sigmas: dict) -> dict:
    """Specimen heights on the rendered plate: the top and the base ring (Specimens.base_ring)
    "clicked" at their exact projections through the TRUE rig plus Gaussian noise of ``click_sigma``
    px, measured as clicked (that sigma) and refined (photometric.refine_height: base plane and top
    fitted to the images; the main job's 'plane' and 'top' modes, with their ``sigmas``). Also how
    far (px) the fits land from the exact projections: the top in both images, the base points'
    right pixels from where the true plane puts their left clicks."""
    folder = work / f"{housing}_specimens"
    gt = json.loads((folder / "ground_truth.json").read_text())
    target = Specimens()
    rng = np.random.default_rng(7)
    rows = {"clicked": [], "fitted": []}
    top_off, plane_off, cases = [], [], []
    for image in gt["images"]:
        left_image = load_grey(folder / "left" / image["name"])
        right_image = load_grey(folder / "right" / image["name"])
        pose = Pose(R=np.array(image["left_from_target"]["R"]), t=np.array(image["left_from_target"]["t_m"]))
        for k, true_h in enumerate(target.heights_m):
            X = pose.apply(np.vstack([target.points[k], target.base_ring(k)]))
            exact_l, exact_r = truth.left.project(X).pixels, truth.right.project(truth.right_from_left(X)).pixels
            if not (np.all(np.isfinite(exact_l)) and np.all(np.isfinite(exact_r))):
                continue
            pl = exact_l + rng.normal(0, click_sigma, exact_l.shape)
            pr = exact_r + rng.normal(0, click_sigma, exact_r.shape)
            m = measure_height(rig, pl, pr, pixel_sigma=click_sigma)
            rows["clicked"].append(((m.height_m - true_h) * 1e3, m.sigma_m * 1e3))
            ql, qr, _ = refine_height(rig, left_image, right_image, pl, pr)
            m = measure_height(rig, ql, qr, pixel_sigma=[sigmas["top"]] + [sigmas["plane"]] * (len(ql) - 1))
            rows["fitted"].append(((m.height_m - true_h) * 1e3, m.sigma_m * 1e3))
            view = np.degrees(np.arccos(abs(pose.R[:, 2] @ X[0]) / np.linalg.norm(X[0])))
            cases.append({"image": image["name"], "specimen": k + 1, "range_m": float(np.linalg.norm(X[0])),
                          "view_off_axis_deg": float(view), "error_mm": rows["fitted"][-1][0]})
            top_off += [ql[0] - exact_l[0], qr[0] - exact_r[0]]
            normal = pose.R[:, 2]
            rays = truth.left.backproject(pl[1:])
            s = (normal @ pose.t - rays.origins @ normal) / (rays.directions @ normal)
            on_plane = rays.origins + s[:, None] * rays.directions
            plane_off += list(qr[1:] - truth.right.project(truth.right_from_left(on_plane)).pixels)
    out = {"click_sigma_px": click_sigma, "sigmas_px": sigmas,
           "top_offset_rms_px": float(np.sqrt(np.mean(np.square(top_off)))),
           "plane_offset_rms_px": float(np.sqrt(np.mean(np.square(plane_off)))),
           "fitted_beyond_0.5mm": [c for c in cases if abs(c["error_mm"]) > 0.5]}
    for how, values in rows.items():
        e, sig = (np.array(v) for v in zip(*values))
        out[how] = {"heights": len(e), "mean_abs_mm": float(np.mean(np.abs(e))), "max_abs_mm": float(np.max(np.abs(e))),
                    "rms_mm": float(np.sqrt(np.mean(e**2))), "mean_sigma_mm": float(np.mean(sig)),
                    "z_spread": float(np.sqrt(np.mean((e / sig) ** 2))),
                    "within_0.5mm_pct": float(np.mean(np.abs(e) <= 0.5) * 100)}
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", required=True, help="the calibration benchmark's folder (renders and rigs)")
    parser.add_argument("--bar-sigma", type=float,
                        help="pixel sigma of a refined bar-end click (px; default: the RMS of the refined ends "
                             "against their exact projections)")
    parser.add_argument("--click-sigma", type=float, nargs="+", default=[0.3, 1.0],
                        help="specimen click noise (px)")
    parser.add_argument("--housings", nargs="+", default=list(HOUSINGS), choices=HOUSINGS)
    args = parser.parse_args()
    work = Path(args.work)
    rigs = {h: (StereoRig.from_dict(json.loads((work / f"{h}_bar" / "ground_truth.json").read_text())["rig"]),
                StereoRig.load_json(work / f"{h}_joint_rig.json")) for h in args.housings}
    jobs = [(h, s) for h in args.housings for s in args.click_sigma]
    sigmas = {k: DEFAULT_PIXEL_SIGMA_PX[k] for k in ("top", "plane")}
    with ProcessPoolExecutor() as pool:  # the fits take seconds per height: one job per housing and noise
        heights = pool.map(specimens, *zip(*[(work, h, *rigs[h], s, sigmas) for h, s in jobs]))
        heights = dict(zip(jobs, heights))
    results = [{"housing": h, "bar": bar(work, h, rigs[h][1], args.bar_sigma),
                "specimens": [heights[h, s] for s in args.click_sigma]} for h in args.housings]
    lines = ["| housing | click sigma (px) | 500 mm bar: mean abs / max error (%) | by distance: mean abs / max / "
             "mean sigma (%) | error / sigma spread (1 = honest) |", "|---|---:|---|---|---:|"]
    for r in results:
        b = r["bar"]
        bins = ", ".join(f"{k}: {v[0]:.3f} / {v[1]:.3f} / {v[2]:.3f}" for k, v in b["bins"].items())
        lines.append(f"| {r['housing']} | {b['pixel_sigma_px']:.3f} | {b['mean_abs_pct']:.3f} / {b['max_abs_pct']:.3f} "
                     f"| {bins} | {b['z_spread']:.2f} |")
    lines += ["", "| housing | click noise (px) | points | heights | error mean abs / max / RMS (mm) | within 0.5 mm "
              "| mean sigma (mm) | error / sigma spread | fit offset: top / base (px RMS) |",
              "|---|---:|---|---:|---|---:|---:|---:|---:|"]
    for r in results:
        for s in r["specimens"]:
            for how in ("clicked", "fitted"):
                m = s[how]
                offsets = (f"{s['top_offset_rms_px']:.3f} / {s['plane_offset_rms_px']:.3f}" if how == "fitted"
                           else "-")
                lines.append(f"| {r['housing']} | {s['click_sigma_px']:g} | {how} | {m['heights']} | "
                             f"{m['mean_abs_mm']:.3f} / {m['max_abs_mm']:.3f} / {m['rms_mm']:.3f} | "
                             f"{m['within_0.5mm_pct']:.0f} % | {m['mean_sigma_mm']:.3f} | {m['z_spread']:.2f} "
                             f"| {offsets} |")
    table = "\n".join(lines)
    md = (table + "\n\nMeasured by `python benchmarks/measurement.py` with the joint calibrations of "
          "benchmarks/calibration_accuracy.py (1600x1200 renders).\n")
    publish("measurement", md, results)
    print(table)


if __name__ == "__main__":
    main()
