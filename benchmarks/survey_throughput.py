"""Survey throughput on Dask: a survey of P pairs run with 1 and with 2 worker processes of a local
cluster; pairs per second, the ratio, the peak memory of a worker; and each pair's own work against
a bare cv2 SGBM of the same rectified pair (the same matcher settings over the survey's disparity
range, without the padding, the exact triangulation, the mesh and the files), measured in the same
run over the first pairs. The pairs: with --renders, a rendered set (benchmarks/survey_model.py
renders 300 pairs of the thick far port at 800x600), else the sample's 10 rendered pairs, each
linked under several names (the same work per pair as a real survey: throughput, not accuracy).

    python benchmarks/survey_throughput.py [--pairs 300] [--renders /tmp/uw_survey300/transect]

Writes benchmarks/results/survey_throughput.md (and .json).
"""

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from accuracy_doc import publish  # noqa: E402

from uw_stereo_addon.geometry.rig import StereoRig  # noqa: E402
from uw_stereo_addon.survey.folder import load_survey  # noqa: E402
from uw_stereo_addon.survey.job import run_survey  # noqa: E402

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
RANGE_M, STEP_PX = (0.5, 3.5), 4
FAST_PAIRS = 10  # pairs whose own work is timed against a bare SGBM


def make_survey(root: Path, pairs: int, renders: Path | None = None) -> Path:
    """A survey folder of ``pairs`` pairs: those of ``renders`` (a rendered set with its
    rig_rendered.json), or the sample's bar and specimen pairs linked under new names."""
    if renders is not None:
        sources = [(p, renders / "right" / p.name) for p in sorted((renders / "left").glob("*.png"))]
        rig = StereoRig.load_json(renders / "rig_rendered.json")
        if len(sources) < pairs:
            raise SystemExit(f"{renders}: {len(sources)} pairs, fewer than --pairs {pairs}")
    else:
        sources = [(SAMPLE / s / "left" / n.name, SAMPLE / s / "right" / n.name)
                   for s in ("bar", "specimens") for n in sorted((SAMPLE / s / "left").glob("*.png"))]
        rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
    for side in ("left", "right"):
        (root / "dive" / side).mkdir(parents=True)
    for k in range(pairs):
        left, right = sources[k % len(sources)]
        (root / "dive" / "left" / f"{k:05d}.png").symlink_to(left)
        (root / "dive" / "right" / f"{k:05d}.png").symlink_to(right)
    rig.save_json(root / "rig.json")
    (root / "survey.json").write_text(json.dumps({"kind": "uw_stereo.survey", "rig": "rig.json", "sets": ["dive"],
                                                  "range_m": list(RANGE_M), "step_px": STEP_PX}))
    return root


def peak_memory_mb(client) -> float:
    import resource

    return max(client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024).values())


def timed_run(survey, out: Path, workers: int) -> dict:
    from distributed import Client, LocalCluster

    from uw_stereo_addon.survey.job import WORKER_MEMORY

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, memory_limit=WORKER_MEMORY,
                      dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:
        t0 = time.perf_counter()
        result = run_survey(survey, out, scheduler=cluster.scheduler_address, progress=lambda msg: None)
        seconds = time.perf_counter() - t0
        return {"workers": workers, "seconds": seconds, "pairs_per_s": result["pairs"] / seconds,
                "peak_worker_mb": peak_memory_mb(client), "failed": result["failed"]}


def pair_vs_sgbm(survey, pairs: int = FAST_PAIRS) -> dict:
    """Each of the first ``pairs`` pairs' survey work against a bare SGBM of it (:func:`one_pair`):
    the median ratios, and every pair's."""
    each = [one_pair(survey, task) for task in survey.tasks()[:pairs]]
    out = {key: float(np.median([e[key] for e in each])) for key in each[0]}
    out["each"] = each
    return out


def one_pair(survey, task) -> dict:
    """One pair's survey work (surface + outputs) against cv2 SGBM of its rectified images alone,
    with the same settings over the survey's disparity range: as is (it leaves the first
    minDisparity + numDisparities columns unmatched) and padded on the left so that every column
    is matched; best of 5 each."""
    import cv2

    from uw_stereo_addon.imaging.imagesets import load_grey
    from uw_stereo_addon.reconstruction.dense import disparity_search
    from uw_stereo_addon.survey.pairs import _maps, process_pair

    cv2.setNumThreads(1)  # as a survey worker runs (process_pair), for all three
    rectification, maps = _maps(task, survey.rig)
    left, right = maps.remap("left", load_grey(task.left)), maps.remap("right", load_grey(task.right))
    lo, num = disparity_search(rectification)
    block = 5  # as reconstruct_pair's default, with its settings: the matcher a user would run on the pair
    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=num, blockSize=block, P1=8 * block**2,
                                 P2=32 * block**2, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                 speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    padded = [cv2.copyMakeBorder(img, 0, 0, lo + num, 0, cv2.BORDER_CONSTANT, value=0) for img in (left, right)]
    best = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, work in (("sgbm", lambda: sgbm.compute(left, right)), ("padded", lambda: sgbm.compute(*padded)),
                           ("pair", lambda: process_pair(task, tmp))):
            times = []
            for _ in range(5):
                t0 = time.perf_counter()
                work()
                times.append(time.perf_counter() - t0)
            best[name] = min(times)
    return {"sgbm_s": best["sgbm"], "padded_s": best["padded"], "pair_s": best["pair"], "min_disparity": lo,
            "num_disparities": num, "ratio": best["pair"] / best["sgbm"], "ratio_padded": best["pair"] / best["padded"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=300)
    ap.add_argument("--renders", type=Path, help="a rendered stereo set (left/, right/, rig_rendered.json)")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="uw_survey_bench_"))
    try:
        survey = load_survey(make_survey(root, args.pairs, args.renders))
        runs = [timed_run(survey, root / f"out{w}", w) for w in (1, 2)]
        fast = pair_vs_sgbm(survey)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    speedup = runs[1]["pairs_per_s"] / runs[0]["pairs_per_s"]
    lines = [f"| workers | {args.pairs} pairs (s) | pairs/s | vs 1 worker | peak memory per worker (MB) |",
             "|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['workers']} | {r['seconds']:.1f} | {r['pairs_per_s']:.2f} | "
              f"{r['pairs_per_s'] / runs[0]['pairs_per_s']:.2f}x | {r['peak_worker_mb']:.0f} |" for r in runs]
    source = f"the rendered set {args.renders}" if args.renders else "the sample's 10 pairs, linked"
    lines += ["", f"The pairs: {source}. One pair's survey work (rectify, a half-size pass for the pair's own "
              f"distances, SGBM over their disparities, exact triangulation, mesh, PLY and summary), the median over "
              f"the first {FAST_PAIRS} pairs, best of 5 each, in the same run: {fast['pair_s'] * 1e3:.0f} ms, "
              f"{fast['ratio']:.2f}x a bare cv2 SGBM of the same rectified pair with the same settings over the "
              f"survey's whole disparity range ({fast['sgbm_s'] * 1e3:.0f} ms; a {fast['num_disparities']:.0f} px "
              f"search for {RANGE_M[0]:g}-{RANGE_M[1]:g} m, which leaves the first "
              f"{fast['min_disparity'] + fast['num_disparities']:.0f} of 800 columns unmatched; pairs from "
              f"{min(e['ratio'] for e in fast['each']):.2f}x to {max(e['ratio'] for e in fast['each']):.2f}x), "
              f"{fast['ratio_padded']:.2f}x the same SGBM on the images padded so that every column is matched "
              f"({fast['padded_s'] * 1e3:.0f} ms); one OpenCV thread each, as a survey worker runs.",
              f"Two workers on this machine's cores: {speedup:.2f}x the pairs per second of one."]
    text = "\n".join(lines)
    renders = f" --renders {args.renders}" if args.renders else ""
    md = text + f"\n\nMeasured by `python benchmarks/survey_throughput.py --pairs {args.pairs}{renders}`.\n"
    publish("survey_throughput", md, {"pairs": args.pairs, "runs": runs, "fast_path": fast})
    print(text)


if __name__ == "__main__":
    main()
