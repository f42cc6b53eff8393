"""Stereo video: frame pairs from two video files, with a frame offset for synchronisation.

:func:`flash_offset` finds the offset automatically from a flash (or any sudden brightening) that
both cameras saw: the frame with the largest rise of mean brightness in each video.
:func:`extract_pairs` writes every ``step``-th left frame k and right frame k + offset as PNGs into
``out/left`` and ``out/right`` (names ``frame_000123.png`` after the LEFT frame number), which is a
stereo set for imagesets.read_stereo_set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..io.files import atomic_output_path, prepare_output_folder


class VideoError(UWStereoError, ValueError):
    """A video that cannot be opened or read, or an offset that leaves no frame pairs."""


def _open(path):
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f"{path}: cannot open it as a video (missing, damaged, or a codec OpenCV lacks)")
    return cap


def frame_count(path) -> int:
    import cv2

    cap = _open(path)
    try:
        return int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()


def brightness(path, max_frames: int = 3000) -> np.ndarray:
    """Mean grey level of each of the first ``max_frames`` frames."""
    import cv2

    cap = _open(path)
    values = []
    try:
        while len(values) < max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            small = cv2.resize(frame, (64, 48), interpolation=cv2.INTER_AREA)
            values.append(float(small.mean()))
    finally:
        cap.release()
    return np.array(values)


def flash_offset(left_video, right_video, *, max_frames: int = 3000) -> int:
    """Right frame index minus left frame index of the same moment, from the largest brightness
    rise in each video (a flash, a light switched on)."""
    jumps = []
    for path in (left_video, right_video):
        b = brightness(path, max_frames)
        if len(b) < 3:
            raise VideoError(f"{path}: fewer than 3 frames readable")
        d = np.diff(b)
        k = int(np.argmax(d))
        if d[k] < 5 * (np.median(np.abs(d)) + 1e-6) or d[k] < 10:
            raise VideoError(f"{path}: no flash found in the first {len(b)} frames (no sudden brightness jump); "
                             f"give the frame offset instead")
        jumps.append(k + 1)
    return jumps[1] - jumps[0]


def extract_pairs(left_video, right_video, out, *, offset: int = 0, step: int = 1, start: int = 0,
                  max_pairs: int | None = None, overwrite: bool = False, progress=None) -> list[str]:
    """Write frame pairs (left k, right k + ``offset``) for k = start, start + step, ... as PNGs
    into ``out``/left and ``out``/right; returns the names written."""
    import cv2

    if step < 1:
        raise VideoError(f"step: expected 1 or more frames, got {step}")
    if max_pairs is not None and max_pairs < 1:
        raise VideoError(f"max_pairs: expected 1 or more pairs (or none: every pair), got {max_pairs}")
    n_left, n_right = frame_count(left_video), frame_count(right_video)
    first = max(start, -offset)
    last = min(n_left, n_right - offset)
    if last <= first:
        raise VideoError(f"offset {offset:+d}: no frame pairs (left {n_left} frames, right {n_right} frames)")
    out = Path(out)
    for side in ("left", "right"):
        prepare_output_folder(out / side)
    caps = [_open(left_video), _open(right_video)]
    names = []
    try:
        # skipped by decoding (grab), not by seeking: seeking is only approximate with many codecs
        # and variable frame rates, and a pair must be the same moment
        for cap, k0 in zip(caps, (first, first + offset)):
            for _ in range(k0):
                if not cap.grab():
                    raise VideoError("a video ended before the first frame pair")
        k = first
        wanted = range(first, last, step)
        total = len(wanted) if max_pairs is None else min(len(wanted), max_pairs)
        while k < last and len(names) < total:
            if (k - first) % step != 0:
                if not all(cap.grab() for cap in caps):
                    break
                k += 1
                continue
            frames = [cap.read() for cap in caps]
            if not all(ok for ok, _ in frames):
                break
            name = f"frame_{k:06d}.png"
            for side, (_, frame) in zip(("left", "right"), frames):
                ok, data = cv2.imencode(".png", frame)
                with atomic_output_path(out / side / name, overwrite=overwrite) as tmp:
                    data.tofile(str(tmp))
            names.append(name)
            if progress is not None:
                progress(len(names), total, name)
            k += 1
    finally:
        for cap in caps:
            cap.release()
    return names
