"""More ways to pair two folders of images (see imagesets for pairing by name and by pattern):

- :func:`pair_by_index`: the k-th left image (natural order of the names) with the k-th right one,
  for cameras whose counters differ but that were triggered together;
- :func:`pair_by_time`: by the EXIF capture time (DateTimeOriginal + SubSecTimeOriginal) of JPEGs,
  after removing a constant clock offset between the cameras (the offset that pairs the most
  images, or one the user gives); the closest pairs are made first, each image in one pair;
  images with no partner within ``tolerance_s`` are left unpaired and listed.

The EXIF reader is a small TIFF-in-APP1 parser (no extra dependency): it reads the tags it needs and
nothing else.
"""

from __future__ import annotations

import struct
from datetime import datetime

import numpy as np

from .imagesets import ImageSetError, StereoSet, _existing_folder, _images, _list, _natural_key, _pair

_EXIF_IFD, _DATETIME_ORIGINAL, _SUBSEC_ORIGINAL = 0x8769, 0x9003, 0x9291


def pair_by_index(left_folder, right_folder) -> StereoSet:
    """Pair the images of two folders by their rank in natural name order."""
    folders = [_existing_folder(left_folder), _existing_folder(right_folder)]
    sides = [sorted(_images(f), key=lambda p: _natural_key(p.name)) for f in folders]
    if len(sides[0]) != len(sides[1]):
        more = 0 if len(sides[0]) > len(sides[1]) else 1
        extra = [p.name for p in sides[more][len(sides[1 - more]):]]
        raise ImageSetError(f"{folders[more]} has {len(sides[more])} images, {folders[1 - more]} {len(sides[1 - more])}: "
                            f"pairing by index needs the same number; the extra ones are {_list(extra)}")
    keys = [f"{k + 1:05d}" for k in range(len(sides[0]))]
    return _pair(folders[0].parent, dict(zip(keys, sides[0])), dict(zip(keys, sides[1])),
                 (f"{folders[0].name}/", f"{folders[1].name}/"), folders)


def exif_time(path) -> float | None:
    """Capture time (s since the epoch, local clock of the camera) from a JPEG's EXIF
    DateTimeOriginal and SubSecTimeOriginal; None if the file has none."""
    try:
        with open(path, "rb") as f:
            if f.read(2) != b"\xff\xd8":
                return None
            while True:
                marker = f.read(2)
                if len(marker) < 2 or marker[0] != 0xFF or marker[1] in (0xD9, 0xDA):
                    return None
                length = struct.unpack(">H", f.read(2))[0]
                if marker[1] == 0xE1:
                    data = f.read(length - 2)
                    if data[:6] == b"Exif\x00\x00":
                        return _tiff_time(data[6:])
                else:
                    f.seek(length - 2, 1)
    except (OSError, struct.error):
        return None


def _tiff_time(tiff: bytes) -> float | None:
    if tiff[:2] not in (b"II", b"MM"):
        return None
    e = "<" if tiff[:2] == b"II" else ">"

    def entries(offset):
        (count,) = struct.unpack_from(e + "H", tiff, offset)
        for k in range(count):
            tag, kind, n, value = struct.unpack_from(e + "HHI4s", tiff, offset + 2 + 12 * k)
            yield tag, kind, n, value

    def ascii_value(n, value):
        raw = value[:n] if n <= 4 else tiff[struct.unpack(e + "I", value)[0]:][:n]
        return raw.split(b"\x00")[0].decode("ascii", "replace").strip()

    try:
        (ifd0,) = struct.unpack_from(e + "I", tiff, 4)
        exif = next((struct.unpack(e + "I", v)[0] for t, _, _, v in entries(ifd0) if t == _EXIF_IFD), None)
        if exif is None:
            return None
        tags = {t: ascii_value(n, v) for t, kind, n, v in entries(exif) if kind == 2
                and t in (_DATETIME_ORIGINAL, _SUBSEC_ORIGINAL)}
        stamp = datetime.strptime(tags[_DATETIME_ORIGINAL], "%Y:%m:%d %H:%M:%S").timestamp()
    except (KeyError, ValueError, struct.error):
        return None
    sub = tags.get(_SUBSEC_ORIGINAL, "")
    return stamp + (float("0." + sub) if sub.isdigit() else 0.0)


def _clock_offset(tl: np.ndarray, tr: np.ndarray, tolerance_s: float) -> float:
    """The offset (right minus left, s) that pairs the most images within ``tolerance_s`` (among all
    left-right differences; ties: the smallest offset), refined as the median of its pairs'
    differences. Shots at a fixed interval make offsets a multiple of it apart nearly as good: the
    gaps and strays of real sets usually decide, else pass the offset."""
    tr_sorted = np.concatenate([[-np.inf], np.sort(tr), [np.inf]])  # padded: every point has two neighbours
    best = None
    for offset in np.unique(np.round((tr[None, :] - tl[:, None]).ravel() / (tolerance_s / 2)) * (tolerance_s / 2)):
        k = np.searchsorted(tr_sorted, tl + offset)
        near = np.where(np.abs(tr_sorted[k - 1] - tl - offset) < np.abs(tr_sorted[k] - tl - offset), k - 1, k)
        d = tr_sorted[near] - tl
        hits = np.abs(d - offset) <= tolerance_s
        key = (int(hits.sum()), -abs(offset))
        if best is None or key > best[0]:
            best = (key, float(np.median(d[hits])) if hits.any() else float(offset))
    return best[1]


def pair_by_time(left_folder, right_folder, *, tolerance_s: float = 0.2,
                 clock_offset_s: float | None = None) -> tuple[StereoSet, list[str]]:
    """Pair two folders of JPEGs by EXIF capture time. Returns the set and the names left unpaired
    (each listed with why). ``clock_offset_s``: right clock minus left clock (estimated when None)."""
    folders = [_existing_folder(left_folder), _existing_folder(right_folder)]
    sides = []
    for folder in folders:
        stamped = []
        missing = []
        for p in sorted(_images(folder), key=lambda p: _natural_key(p.name)):
            t = exif_time(p)
            (missing if t is None else stamped).append(p if t is None else (t, p))
        if missing:
            raise ImageSetError(f"{folder}: {_list([p.name for p in missing])} have no EXIF capture time; pair by name "
                                f"or by index instead")
        if not stamped:
            raise ImageSetError(f"{folder}: no images")
        sides.append(stamped)
    tl = np.array([t for t, _ in sides[0]])
    tr = np.array([t for t, _ in sides[1]])
    if clock_offset_s is None:
        clock_offset_s = _clock_offset(tl, tr, tolerance_s)
    # the closest pairs first, each image in one pair at most (near-optimal for times on a line)
    gaps = np.abs(tr[None, :] - clock_offset_s - tl[:, None])
    candidates = np.argwhere(gaps <= tolerance_s)
    taken_l, taken_r = {}, set()
    for i, j in candidates[np.argsort(gaps[candidates[:, 0], candidates[:, 1]], kind="stable")]:
        if i not in taken_l and j not in taken_r:
            taken_l[int(i)] = int(j)
            taken_r.add(int(j))
    left, right, unpaired = {}, {}, []
    for i, (_, p) in enumerate(sides[0]):
        if i in taken_l:
            key = f"{len(left) + 1:05d}"
            left[key], right[key] = p, sides[1][taken_l[i]][1]
        else:
            near = float(gaps[i].min())
            why = "its nearest right image is paired closer" if near <= tolerance_s else f"nearest right image {near:.2f} s away"
            unpaired.append(f"{p.name} (left: {why})")
    unpaired += [f"{p.name} (right: no left image within {tolerance_s:g} s)" for j, (_, p) in enumerate(sides[1])
                 if j not in taken_r]
    if not left:
        raise ImageSetError(f"no image pairs within {tolerance_s:g} s of each other (clock offset "
                            f"{clock_offset_s:+.2f} s); check the cameras' clocks or pass the offset")
    return _pair(folders[0].parent, left, right, (f"{folders[0].name}/", f"{folders[1].name}/"),
                 folders), unpaired
