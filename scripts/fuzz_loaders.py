"""Fuzz the core's file loaders: mutated files must load as valid objects or raise a UWStereoError.

Each loader is fed mutations of real seeds (the sample project's files and small files written by
the product's own writers): truncation, byte flips, inserts and deletes for every format; for JSON,
a value replaced by None, "", "x", -1, 0, +-1e308, NaN, 10**400, [], {}, True or deep lists, a key
deleted or duplicated, values swapped, the wrong top-level type; for CSV, columns dropped,
duplicated or renamed, non-numeric cells, empty and ragged rows, a BOM, UTF-16, very long lines and
unbalanced quotes; for PLY, header counts that lie, face indices out of range, a cut body; for
images, header sizes changed. Case ``i`` of seed ``S`` uses ``numpy.random.default_rng([S, i])``,
so any case is reproduced on its own.

A case passes when the loader returns a result that passes the loader's sanity check (finite
numbers where the model needs them, faces within the vertices, ...) or raises a UWStereoError;
anything else (another exception, a nonsense result, a case running past the time limit) fails.

    .venv/bin/python scripts/fuzz_loaders.py [--cases 20000] [--seed 0] [--loader rig ...] [--keep DIR]

prints a table (cases, loaded, project errors, failures by type) and, with ``--keep``, writes
each failing input to DIR/<loader>/<seed>-<case><suffix> with a .txt of what went wrong.
tests/core/test_loader_fuzz.py runs a few thousand cases of the same fuzzer.
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import json
import math
import shutil
import signal
import struct
import sys
import tempfile
import time
import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from uw_stereo_addon.errors import UWStereoError

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
CASE_TIME_LIMIT_S = 10.0  # a case running longer is a failure (a loader must never hang)


# ---------------------------------------------------------------------- byte mutations (every format)
def _truncate(data: bytes, rng) -> bytes:
    return data[:int(rng.integers(0, len(data) + 1))]


def _flip(data: bytes, rng) -> bytes:
    if not data:
        return data
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 5))):
        k = int(rng.integers(len(b)))
        b[k] = int(rng.integers(256)) if rng.random() < 0.5 else b[k] ^ (1 << int(rng.integers(8)))
    return bytes(b)


_INTERESTING = [b"\x00", b"\xff", b"\xfe\xff", b"\"", b",", b"\n", b"\r", b"{", b"[", b"]", b"}", b"-", b"9" * 30,
                b"e999", b"NaN", b"Infinity", b"\xc3", b"\xed\xa0\x80", b"null", b":"]


def _insert(data: bytes, rng) -> bytes:
    k = int(rng.integers(0, len(data) + 1))
    piece = _INTERESTING[int(rng.integers(len(_INTERESTING)))] if rng.random() < 0.6 \
        else rng.integers(0, 256, int(rng.integers(1, 8)), dtype=np.uint8).tobytes()
    return data[:k] + piece + data[k:]


def _delete(data: bytes, rng) -> bytes:
    if not data:
        return data
    k = int(rng.integers(len(data)))
    return data[:k] + data[k + int(rng.integers(1, 16)):]


BYTE_MUTATIONS = (_truncate, _flip, _insert, _delete)


# ---------------------------------------------------------------------- JSON (structure-aware)
class _Raw(str):
    """JSON text written as it is (deep lists, NaN, duplicate keys)."""


class _Pairs:
    """A JSON object written from (key, value) pairs, so a key can appear twice (a leaf to the
    mutations that follow)."""

    def __init__(self, pairs):
        self.pairs = list(pairs)


def _deep(depth: int) -> _Raw:
    return _Raw("[" * depth + "]" * depth)


JSON_SPECIALS = [None, "", "x", -1, 0, 1e308, -1e308, _Raw("NaN"), _Raw("-Infinity"), 10 ** 400, [], {}, True,
                 _deep(50), _deep(100_000), 0.5, "1.5", [1, 2], [[1, 2, 3]] * 3, {"x": 1}]


def dump_json(o) -> str:
    """JSON text of ``o``, with the markers above written as they say."""
    if isinstance(o, _Raw):
        return str(o)
    if isinstance(o, _Pairs):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {dump_json(v)}" for k, v in o.pairs) + "}"
    if isinstance(o, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {dump_json(v)}" for k, v in o.items()) + "}"
    if isinstance(o, list):
        return "[" + ", ".join(dump_json(v) for v in o) + "]"
    if isinstance(o, float) and not math.isfinite(o):
        return "NaN" if math.isnan(o) else ("Infinity" if o > 0 else "-Infinity")
    return json.dumps(o)


def _json_paths(o, path=()):
    """Every (path, node) of the document, the root first."""
    yield path, o
    if isinstance(o, dict):
        for k, v in o.items():
            yield from _json_paths(v, path + (k,))
    elif isinstance(o, list):
        for i, v in enumerate(o):
            yield from _json_paths(v, path + (i,))


def _set(doc, path, value):
    if not path:
        return value
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return doc


def _json_mutation(doc, rng):
    paths = list(_json_paths(doc))
    what = int(rng.integers(6))
    path, node = paths[int(rng.integers(len(paths)))]
    if what <= 1:  # a value replaced by a special one (twice as often as the rest)
        return _set(doc, path, JSON_SPECIALS[int(rng.integers(len(JSON_SPECIALS)))])
    if what == 2:  # a key deleted
        keyed = [p for p, _ in paths if p and isinstance(p[-1], str)]
        if keyed:
            p = keyed[int(rng.integers(len(keyed)))]
            parent = doc
            for k in p[:-1]:
                parent = parent[k]
            del parent[p[-1]]
        return doc
    if what == 3:  # a key duplicated (the second value a special one)
        objects = [(p, n) for p, n in paths if isinstance(n, dict) and n]
        if not objects:
            return doc
        p, n = objects[int(rng.integers(len(objects)))]
        pairs = _Pairs(n.items())
        k = list(n)[int(rng.integers(len(n)))]
        pairs.pairs.insert(int(rng.integers(len(pairs.pairs) + 1)), (k, JSON_SPECIALS[int(rng.integers(len(JSON_SPECIALS)))]))
        return _set(doc, p, pairs)
    if what == 4:  # a value replaced by another one of the document (a number where an object is, ...)
        if path:
            return _set(doc, path, copy.deepcopy(paths[int(rng.integers(len(paths)))][1]))
        return doc
    # the wrong top-level type, or a list grown / emptied
    if not path or rng.random() < 0.3:
        return [doc] if rng.random() < 0.5 else JSON_SPECIALS[int(rng.integers(len(JSON_SPECIALS)))]
    if isinstance(node, list):
        return _set(doc, path, node * int(rng.integers(0, 4)))
    return doc


def mutate_json(data: bytes, rng) -> bytes:
    try:
        doc = json.loads(data.decode("utf-8-sig"))
    except ValueError:
        return BYTE_MUTATIONS[int(rng.integers(4))](data, rng)
    for _ in range(int(rng.integers(1, 4))):
        doc = _json_mutation(doc, rng)
    text = dump_json(doc)
    return text.encode("utf-8")


# ---------------------------------------------------------------------- CSV (structure-aware)
CSV_CELLS = ["x", "", " ", "nan", "NaN", "inf", "-inf", "1e999", "-", "1,5", "0x10", "1_000", "\u00e9", "1e-400",
             "9" * 400, "\"", "None", "True", "-1", "0", "  12.5  "]


def _csv_mutation(rows: list[list[str]], rng) -> list[list[str]]:
    width = max((len(r) for r in rows), default=0)
    what = int(rng.integers(9))
    if what == 0 and width:  # a column dropped
        j = int(rng.integers(width))
        return [r[:j] + r[j + 1:] for r in rows]
    if what == 1 and width:  # a column duplicated
        j = int(rng.integers(width))
        return [r[:j + 1] + r[j:j + 1] + r[j + 1:] for r in rows]
    if what == 2 and rows and rows[0]:  # a column renamed
        j = int(rng.integers(len(rows[0])))
        rows[0][j] = ["", "x", rows[0][j].upper(), rows[0][j] + " ", "\ufeff" + rows[0][j]][int(rng.integers(5))]
        return rows
    if what in (3, 4) and len(rows) > 1:  # a cell not a number
        i = int(rng.integers(1, len(rows)))
        if rows[i]:
            rows[i][int(rng.integers(len(rows[i])))] = CSV_CELLS[int(rng.integers(len(CSV_CELLS)))]
        return rows
    if what == 5:  # empty rows, rows of commas
        rows.insert(int(rng.integers(len(rows) + 1)), [] if rng.random() < 0.5 else [""] * width)
        return rows
    if what == 6 and rows:  # a ragged row
        i = int(rng.integers(len(rows)))
        rows[i] = rows[i][:int(rng.integers(len(rows[i]) + 1))] if rng.random() < 0.5 else rows[i] + ["1"] * 3
        return rows
    if what == 7 and rows:  # rows duplicated or removed
        i = int(rng.integers(len(rows)))
        return rows[:i] + rows[i:] * int(rng.integers(0, 3)) if rng.random() < 0.5 else rows[:i] + rows[i + 1:]
    if what == 8 and len(rows) > 1:  # a very long cell
        i = int(rng.integers(1, len(rows)))
        if rows[i]:
            rows[i][int(rng.integers(len(rows[i])))] = "1" * int(rng.choice([1000, 140_000]))
    return rows


def mutate_csv(data: bytes, rng) -> bytes:
    try:
        rows = list(csv.reader(io.StringIO(data.decode("utf-8-sig"))))
    except (UnicodeDecodeError, csv.Error):
        return BYTE_MUTATIONS[int(rng.integers(4))](data, rng)
    for _ in range(int(rng.integers(1, 4))):
        rows = _csv_mutation(rows, rng)
    buf = io.StringIO()
    csv.writer(buf, lineterminator=["\n", "\r\n", "\r"][int(rng.integers(3))]).writerows(rows)
    text = buf.getvalue()
    if rng.random() < 0.15 and text:  # an unbalanced quote
        k = int(rng.integers(len(text)))
        text = text[:k] + "\"" + text[k:]
    encoding = rng.random()
    if encoding < 0.08:
        return "\ufeff".encode() + text.encode("utf-8")
    if encoding < 0.14:
        return text.encode("utf-16")
    if encoding < 0.18:
        return text.encode("latin-1", "replace")
    return text.encode("utf-8")


# ---------------------------------------------------------------------- PLY and images
def mutate_ply(data: bytes, rng) -> bytes:
    end = data.find(b"end_header\n")
    if end < 0:
        return BYTE_MUTATIONS[int(rng.integers(4))](data, rng)
    header, body = data[:end].decode("ascii", "replace").split("\n"), data[end + len(b"end_header\n"):]
    counts = {line.split()[1]: i for i, line in enumerate(header) if line.startswith("element ") and
              len(line.split()) == 3}
    what = int(rng.integers(5))
    if what == 0 and counts:  # a count that lies
        name = list(counts)[int(rng.integers(len(counts)))]
        i = counts[name]
        n = int(header[i].split()[2]) if header[i].split()[2].lstrip("-").isdigit() else 0
        header[i] = f"element {name} " + str(rng.choice([n + 1, n - 1, 0, -1, -13, 10 ** 12, 2 ** 63, 10 ** 30]))
    elif what == 1 and {"vertex", "face"} <= set(counts):  # two counts that lie and keep the size (15 v + 13 f)
        k = int(rng.integers(-3, 4))
        for name, step in (("vertex", 13 * k), ("face", -15 * k)):
            i = counts[name]
            n = int(header[i].split()[2]) if header[i].split()[2].lstrip("-").isdigit() else 0
            header[i] = f"element {name} {n + step}"
    elif what == 2 and {"vertex", "face"} <= set(counts):  # a face index out of range, or not a triangle
        try:
            nv, nf = (int(header[counts[n]].split()[2]) for n in ("vertex", "face"))
        except ValueError:
            nv = nf = 0
        if nf > 0 and len(body) == 15 * nv + 13 * nf:
            b = bytearray(body)
            f = 15 * nv + 13 * int(rng.integers(nf))
            if rng.random() < 0.8:
                struct.pack_into("<i", b, f + 1 + 4 * int(rng.integers(3)),
                                 int(rng.choice([nv, nv + 1, -1, 2 ** 31 - 1, -2 ** 31])))
            else:
                b[f] = int(rng.choice([0, 2, 4, 255]))
            body = bytes(b)
    elif what == 3:  # a non-finite vertex coordinate
        try:
            nv = int(header[counts["vertex"]].split()[2])
        except (KeyError, ValueError):
            nv = 0
        if nv > 0 and len(body) >= 15 * nv:
            b = bytearray(body)
            struct.pack_into("<f", b, 15 * int(rng.integers(nv)) + 4 * int(rng.integers(3)),
                             float(rng.choice([np.nan, np.inf, -np.inf, 3e38])))
            body = bytes(b)
    else:  # a header line changed
        i = int(rng.integers(len(header)))
        header[i] = ["", "format ascii 1.0", "format binary_big_endian 1.0", "property double x",
                     "element vertex", "element vertex x", "element vertex 1 2", "comment x"][int(rng.integers(8))]
    out = ("\n".join(header)).encode("ascii", "replace") + b"end_header\n" + body
    return _truncate(out, rng) if rng.random() < 0.2 else out


def mutate_image(data: bytes, rng) -> bytes:
    b = bytearray(data)
    w, h = (int(v) for v in rng.integers(0, 1024, 2))
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(b) >= 33 and rng.random() < 0.5:  # IHDR, its CRC kept right
        struct.pack_into(">II", b, 16, w, h)
        if rng.random() < 0.5:
            b[24:26] = bytes(int(v) for v in rng.choice([0, 1, 2, 3, 4, 6, 8, 16, 255], 2))  # bit depth, colour type
        struct.pack_into(">I", b, 29, zlib.crc32(bytes(b[12:29])))
        return bytes(b)
    k = data.find(b"\xff\xc0")
    if k > 0 and len(b) >= k + 9 and rng.random() < 0.5:
        struct.pack_into(">HH", b, k + 5, h, w)
        return bytes(b)
    return BYTE_MUTATIONS[int(rng.integers(4))](data, rng)


STRUCTURED = {"json": mutate_json, "csv": mutate_csv, "ply": mutate_ply, "image": mutate_image}


def mutate(kind: str, data: bytes, rng) -> bytes:
    """One case: structure-aware mutations (most cases) and/or byte mutations of ``data``."""
    if rng.random() < 0.7:
        data = STRUCTURED[kind](data, rng)
        if rng.random() < 0.2:
            data = BYTE_MUTATIONS[int(rng.integers(4))](data, rng)
        return data
    for _ in range(int(rng.integers(1, 4))):
        data = BYTE_MUTATIONS[int(rng.integers(4))](data, rng)
    return data


# ---------------------------------------------------------------------- the loaders and their seeds
@dataclass
class Loader:
    """A loader under test: ``prepare(work)`` makes its seeds (bytes) and anything beside them in
    ``work``; a case is written to ``work / filename`` and given to ``load(path)``; ``check(result)``
    returns what is wrong with a result (None: it is sane)."""

    name: str
    kind: str
    filename: str
    prepare: Callable[[Path], list[bytes]]
    load: Callable[[Path], object]
    check: Callable[[object], str | None]


def _finite(*values) -> bool:
    return all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in values)


def _rig_seeds(work: Path) -> list[bytes]:
    from uw_stereo_addon.geometry.rig import StereoRig

    text = (SAMPLE / "rig.json").read_bytes()
    d = json.loads(text)
    names = ["left.tilt_a", "left.interface_distance_m", "n_water", "rig.tx_m", "right.fx"]
    d["metadata"] = dict(d.get("metadata", {}), parameter_covariance={
        "names": names, "matrix": np.diag([1e-6, 1e-6, 1e-8, 1e-8, 1.0]).tolist()})
    air = StereoRig.from_dict(d)
    air = StereoRig(left=type(air.left)(pinhole=air.left.pinhole, port=None), right=air.right, R=air.R, T=air.T,
                    metadata={})
    return [text, json.dumps(d, indent=1).encode(), json.dumps(air.to_dict()).encode()]


def _load_rig(path: Path):
    from uw_stereo_addon.geometry.rig import StereoRig
    from uw_stereo_addon.reconstruction.uncertainty import calibration_covariance

    rig = StereoRig.load_json(path)
    return rig, calibration_covariance(rig)


def _check_rig(result) -> str | None:
    rig, cov = result
    for side in ("left", "right"):
        cam = getattr(rig, side)
        p = cam.pinhole
        if not (_finite(p.K, p.dist) and p.fx > 0 and p.fy > 0):
            return f"{side}: K {p.K.tolist()} dist {p.dist.tolist()}"
        if cam.port is not None:
            port = cam.port
            values = [port.interface_distance_m, port.glass_thickness_m, port.n_air, port.n_glass, port.n_water]
            if not (_finite(port.normal, values) and min(values[:2]) >= 0 and min(values[2:]) >= 1
                    and port.normal[2] > 0):  # FlatPort's rules: d, t >= 0 (d = 0: lens on the glass), n >= 1
                return f"{side}: port {port}"
    if not (_finite(rig.R, rig.T) and np.allclose(rig.R @ rig.R.T, np.eye(3), atol=1e-6)):
        return f"R {rig.R.tolist()} T {rig.T.tolist()}"
    if cov is not None and not _finite(cov[1]):
        return f"covariance {cov}"
    return None


def _project_seeds(work: Path) -> list[bytes]:
    for name in ("air", "water", "bar", "specimens", "clicks.csv", "truth.json"):
        if not (work / name).exists():
            (work / name).symlink_to(SAMPLE / name)
    d = json.loads((SAMPLE / "project.json").read_text())
    d2 = dict(d, water={"n_water": 1.34}, pixel_sigma_px=0.2,
              quality={"max_sigma_pct": 1.0, "max_range_m": 3.0}, working_range_m=["0.5", "3"])
    d2["housings"]["left"]["port_distance_guess_mm"] = 20.0
    return [(SAMPLE / "project.json").read_bytes(), json.dumps(d2).encode()]


def _load_project(path: Path):
    from uw_stereo_addon.project.config import load_project

    return load_project(path.parent)


def _check_project(p) -> str | None:
    for f in p.facts:
        values = [f.glass_thickness_m, f.n_glass, f.n_water, f.initial_distance_m]
        if not _finite(values):
            return f"housing facts {f}"
    near, far = p.range_m
    if not (0 < near < far and math.isfinite(far)):
        return f"range_m {p.range_m}"
    if not all(0 < v < 100 for v in p.pixel_sigma_px.values()):
        return f"pixel_sigma_px {p.pixel_sigma_px}"
    if not all(isinstance(v, Path) for v in (p.air, p.water, *p.scenes.values())):
        return "set folders"
    return None


def _truth_seeds(work: Path) -> list[bytes]:
    return [(SAMPLE / "truth.json").read_bytes()]


def _load_truth(path: Path):
    from uw_stereo_addon.project.config import read_truth

    return read_truth(path)


def _check_truth(truth) -> str | None:
    if truth is None:
        return None
    for name, m in truth["measurements"].items():
        if not (isinstance(m["value_mm"], float) and math.isfinite(m["value_mm"])):
            return f"{name}: value_mm {m['value_mm']!r}"
    return None


def _clicks_seeds(work: Path) -> list[bytes]:
    return [(SAMPLE / "clicks.csv").read_bytes()]


def _load_clicks(path: Path):
    from uw_stereo_addon.project.clicks import read_clicks

    return read_clicks(path, {"bar": SAMPLE / "bar", "specimens": SAMPLE / "specimens"})


def _check_clicks(clicked) -> str | None:
    for m in clicked:
        if m.kind not in ("length", "height") or not _finite(m.left, m.right):
            return f"{m.name}: kind {m.kind!r}, left {m.left}, right {m.right}"
        if not all(isinstance(v, str) for v in (m.set, m.pair, m.name, *m.points, *m.refine)):
            return f"{m.name}: a text field is not text ({m.set!r}, {m.pair!r}, {m.points}, {m.refine})"
        if len(m.points) != len(m.left) or np.asarray(m.left, float).shape != (len(m.left), 2):
            return f"{m.name}: {len(m.points)} points, left {m.left}"
    return None


DETECTIONS_CSV = ("image,category,score,x1,y1,x2,y2,box_x,box_y,box_w,box_h\n"
                  "bar/left/0000.png,bar,0.9,277.4,368.4,407.2,430.0,270,360,140,75\n"
                  "bar/right/0000.png,bar,0.8,237.0,364.2,372.1,425.3,,,,\n"
                  "bar/left/0001.png,fish,,,,,,100,80,150,110\n")


def _detection_seeds(work: Path) -> list[bytes]:
    return [(SAMPLE / "detections.json").read_bytes()]


def _detection_csv_seeds(work: Path) -> list[bytes]:
    return [DETECTIONS_CSV.encode()]


def _load_detections(path: Path):
    from uw_stereo_addon.measurement.detections import read_detections

    return read_detections(path, pixel_origin="corner")


def _check_detections(detections) -> str | None:
    for d in detections:
        kp = np.asarray(d.keypoints)
        if kp.ndim != 2 or kp.shape[1] != 2 or kp.dtype.kind != "f" or np.any(np.isinf(kp)):
            return f"{d.image}: keypoints {kp!r}"
        if d.box is not None and not (len(d.box) == 4 and _finite(d.box) and d.box[2] >= 0 and d.box[3] >= 0):
            return f"{d.image}: box {d.box}"
        if not (isinstance(d.image, str) and isinstance(d.category, str) and isinstance(d.score, float)):
            return f"{d.image!r}: image, category or score of the wrong type ({d.category!r}, {d.score!r})"
        if np.isinf(d.score):
            return f"{d.image}: score {d.score}"
    return None


def _dataset_seeds(work: Path) -> list[bytes]:
    from uw_stereo_addon.measurement.dataset import Record, write_dataset

    records = [
        Record("bar (0000)", "length", 500.2, [[0.1, 0.0, 1.2], [0.6, 0.01, 1.25]], pixels=[[277.4, 368.4, 237.0, 364.2],
               [407.2, 430.0, 372.1, 425.3]], sigma_mm=1.5, range_m=1.2, gap_mm=0.3, reprojection_px=0.2,
               uid="a1", set="bar", pair="frame_000012.png", species="Diplodus sargus", comment="a, \"quoted\""),
        Record("height", "height", 35.0, [[0.0, 0.0, 1.0], [0.0, 0.03, 1.0]], sigma_mm=0.8),
        Record("plane", "plane", 0.4, [[0, 0, 1], [1, 0, 1], [0, 1, 1.1]]),
        Record("n", "count", float("nan"), [[0.2, 0.1, 2.0]], number=3, time_s=12.5),
    ]
    path = work / "seed_dataset.csv"
    write_dataset(path, records, overwrite=True)
    return [path.read_bytes()]


def _load_dataset(path: Path):
    from uw_stereo_addon.measurement.dataset import read_dataset

    return read_dataset(path)


def _check_dataset(records) -> str | None:
    from uw_stereo_addon.measurement.dataset import KINDS

    for r in records:
        if r.kind not in KINDS or r.points_m.ndim != 2 or r.points_m.shape[1] != 3 or not _finite(r.points_m):
            return f"{r.label}: kind {r.kind!r}, points {r.points_m!r}"
        if r.pixels.ndim != 2 or r.pixels.shape[1] != 4:
            return f"{r.label}: pixels {r.pixels!r}"
        if not (isinstance(r.frame, int) and isinstance(r.number, int)):
            return f"{r.label}: frame {r.frame!r}, number {r.number!r}"
        if np.isinf([r.value_mm, r.sigma_mm, r.range_m, r.time_s]).any():
            return f"{r.label}: infinite value, sigma, range or time"
    return None


def _ply_seeds(work: Path) -> list[bytes]:
    from uw_stereo_addon.io.ply import write_ply

    points = np.array([[0, 0, 1], [0.1, 0, 1], [0, 0.1, 1], [0.1, 0.1, 1.05], [0.2, 0.1, 1.1]], float)
    grey = np.array([0, 50, 100, 200, 255], np.uint8)
    seeds = []
    for k, faces in enumerate((np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3]]), None)):
        path = work / f"seed{k}.ply"
        write_ply(path, points, grey, faces, overwrite=True)
        seeds.append(path.read_bytes())
    return seeds


def _load_ply(path: Path):
    from uw_stereo_addon.io.ply import read_ply

    return read_ply(path)


def _check_ply(result) -> str | None:
    vertices, faces = result
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not _finite(vertices):
        return f"vertices {vertices!r}"
    if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and (faces.min() < 0 or faces.max() >= len(vertices))):
        return f"faces {faces!r} of {len(vertices)} vertices"
    return None


TABLE_COLUMNS = ("xl", "yl", "xr", "yr")


def _table_seeds(work: Path) -> list[bytes]:
    from uw_stereo_addon.io.tables import write_table

    path = work / "seed_table.csv"
    write_table(path, {"xl": np.array([800.0, 277.37]), "yl": np.array([600.0, 368.38]),
                       "xr": np.array([760.0, 237.02]), "yr": np.array([600.0, 364.2]),
                       "label": np.array(["a", "b"], dtype=object)}, overwrite=True)
    return [path.read_bytes(), b"xl,yl,xr,yr\n800,600,760,600\n"]


def _load_table(path: Path):
    from uw_stereo_addon.io.tables import read_columns

    return read_columns(path, TABLE_COLUMNS)


def _check_table(columns) -> str | None:
    lengths = {len(v) for v in columns.values()}
    if set(columns) != set(TABLE_COLUMNS) or len(lengths) != 1 or 0 in lengths:
        return f"columns {list(columns)} of lengths {lengths}"
    if not all(v.dtype == float and v.ndim == 1 and _finite(v) for v in columns.values()):
        return f"columns {columns}"
    return None


DESIGN = {"kind": "uw-stereo rig design", "schema_version": 1, "name": "GoPro-like, 300 mm",
          "image_size_px": [1920, 1080], "pixel_pitch_um": 1.55, "focal_length_mm": 3.0, "baseline_mm": 300,
          "toe_in_deg": 3, "port": {"type": "flat", "interface_distance_mm": 10, "glass_thickness_mm": 5,
                                    "n_glass": 1.49, "tilt_deg": 0}, "water": {"n_water": 1.34}}


def _design_seeds(work: Path) -> list[bytes]:
    air = dict(DESIGN, port={"type": "air"}, water={"temperature_c": 12, "salinity_psu": 30, "wavelength_nm": 500})
    return [json.dumps(DESIGN, indent=1).encode(), json.dumps(air).encode()]


def _load_design(path: Path):
    from uw_stereo_addon.planning.design import RigDesign

    design = RigDesign.load_json(path)
    return design, design.rig()  # as cli/plan.py uses it


def _check_design(result) -> str | None:
    design, rig = result
    if not (math.isfinite(design.focal_px) and design.focal_px > 0):
        return f"focal_px {design.focal_px}"
    return _check_rig((rig, None))


def _image_seeds(work: Path) -> list[bytes]:
    import cv2

    grey = cv2.imread(str(SAMPLE / "bar" / "left" / "0000.png"), cv2.IMREAD_GRAYSCALE)[250:298, 250:314]
    colour = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    return [cv2.imencode(".png", grey)[1].tobytes(), cv2.imencode(".jpg", colour)[1].tobytes(),
            cv2.imencode(".png", (grey.astype(np.uint16) * 257))[1].tobytes()]


def _load_image(path: Path):
    from uw_stereo_addon.imaging.imagesets import load_grey

    return load_grey(path)


def _check_image(image) -> str | None:
    if not (isinstance(image, np.ndarray) and image.ndim == 2 and image.dtype == np.uint8 and image.size):
        return f"image of shape {getattr(image, 'shape', None)} and dtype {getattr(image, 'dtype', None)}"
    return None


LOADERS = {loader.name: loader for loader in (
    Loader("rig", "json", "rig.json", _rig_seeds, _load_rig, _check_rig),
    Loader("project", "json", "project.json", _project_seeds, _load_project, _check_project),
    Loader("truth", "json", "truth.json", _truth_seeds, _load_truth, _check_truth),
    Loader("clicks", "csv", "clicks.csv", _clicks_seeds, _load_clicks, _check_clicks),
    Loader("detections", "json", "detections.json", _detection_seeds, _load_detections, _check_detections),
    Loader("detections_csv", "csv", "detections.csv", _detection_csv_seeds, _load_detections, _check_detections),
    Loader("dataset", "csv", "measurements.csv", _dataset_seeds, _load_dataset, _check_dataset),
    Loader("ply", "ply", "surface.ply", _ply_seeds, _load_ply, _check_ply),
    Loader("table", "csv", "pairs.csv", _table_seeds, _load_table, _check_table),
    Loader("design", "json", "design.json", _design_seeds, _load_design, _check_design),
    Loader("image_png", "image", "image.png", lambda w: _image_seeds(w)[::2], _load_image, _check_image),
    Loader("image_jpg", "image", "image.jpg", lambda w: _image_seeds(w)[1:2], _load_image, _check_image),
)}


# ---------------------------------------------------------------------- running cases
@dataclass
class Outcome:
    """One case: ``status`` 'loaded', 'project error' or 'failure'; ``what`` the exception type (or
    'nonsense', 'timeout'); ``detail`` the message."""

    loader: str
    seed: int
    case: int
    data: bytes
    status: str
    what: str = ""
    detail: str = ""

    def describe(self, limit: int = 300) -> str:
        return (f"loader {self.loader}, seed {self.seed}, case {self.case}: {self.what}: {self.detail[:limit]}\n"
                f"  input ({len(self.data)} bytes): {shorten(self.data, limit)}")


def shorten(data: bytes, limit: int = 300) -> str:
    if len(data) <= limit:
        return repr(data)
    return f"{data[:limit // 2]!r} ... {data[-limit // 2:]!r}"


class _CaseTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise _CaseTimeout()


def case_input(loader: Loader, seeds: list[bytes], seed: int, case: int) -> bytes:
    rng = np.random.default_rng([seed, case])
    return mutate(loader.kind, seeds[int(rng.integers(len(seeds)))], rng)


def run_case(loader: Loader, work: Path, data: bytes, seed: int, case: int) -> Outcome:
    """Write ``data`` as the loader's file in ``work``, load it and judge the result."""
    path = work / loader.filename
    path.write_bytes(data)
    use_alarm = hasattr(signal, "SIGALRM")
    if use_alarm:
        previous = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, CASE_TIME_LIMIT_S)
    try:
        result = loader.load(path)
    except UWStereoError as e:
        if not str(e).strip():
            return Outcome(loader.name, seed, case, data, "failure", type(e).__name__, "a project error without a message")
        return Outcome(loader.name, seed, case, data, "project error", type(e).__name__, str(e))
    except _CaseTimeout:
        return Outcome(loader.name, seed, case, data, "failure", "timeout", f"ran past {CASE_TIME_LIMIT_S} s")
    except Exception as e:  # noqa: BLE001 -- the fuzzer's point: anything else is a finding
        return Outcome(loader.name, seed, case, data, "failure", type(e).__name__, str(e))
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    problem = loader.check(result)
    if problem:
        return Outcome(loader.name, seed, case, data, "failure", "nonsense", problem)
    return Outcome(loader.name, seed, case, data, "loaded")


def fuzz(loader: Loader, work: Path, cases: int, seed: int, first: int = 0):
    """Yield the Outcome of cases ``first`` .. ``first + cases - 1`` of ``loader``."""
    work.mkdir(parents=True, exist_ok=True)
    seeds = loader.prepare(work)
    for case in range(first, first + cases):
        yield run_case(loader, work, case_input(loader, seeds, seed, case), seed, case)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=20000, help="cases in all, shared among the loaders (default 20000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--loader", action="append", choices=sorted(LOADERS), help="only this loader (repeatable)")
    p.add_argument("--keep", type=Path, help="write the failing inputs to this folder")
    p.add_argument("--first", type=int, default=0, help="the first case index (to rerun one case: --cases 1)")
    args = p.parse_args(argv)
    names = args.loader or list(LOADERS)
    per = max(1, args.cases // len(names))
    print(f"{'loader':<16}{'cases':>8}{'loaded':>8}{'errors':>8}{'fail':>6}  failures by type  ({per} cases each, "
          f"seed {args.seed})")
    total_fail = 0
    with tempfile.TemporaryDirectory(prefix="uws_fuzz_") as tmp:
        for name in names:
            start, counts, kinds, shown = time.perf_counter(), Counter(), Counter(), []
            for out in fuzz(LOADERS[name], Path(tmp) / name, per, args.seed, args.first):
                counts[out.status] += 1
                if out.status == "failure":
                    kinds[out.what] += 1
                    if kinds[out.what] <= 2:
                        shown.append(out)
                    if args.keep:
                        folder = args.keep / name
                        folder.mkdir(parents=True, exist_ok=True)
                        stem = f"{args.seed}-{out.case}"
                        (folder / f"{stem}{Path(LOADERS[name].filename).suffix}").write_bytes(out.data)
                        (folder / f"{stem}.txt").write_text(out.describe(limit=2000) + "\n")
            total_fail += counts["failure"]
            by_type = ", ".join(f"{k} {v}" for k, v in kinds.most_common()) or "-"
            print(f"{name:<16}{per:>8}{counts['loaded']:>8}{counts['project error']:>8}{counts['failure']:>6}  "
                  f"{by_type}  [{time.perf_counter() - start:.1f} s]", flush=True)
            for out in shown:
                print("    " + out.describe(limit=160).replace("\n", "\n    "))
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"failures: {total_fail}")
    return 1 if total_fail else 0


if __name__ == "__main__":
    sys.exit(main())
