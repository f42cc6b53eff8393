"""Stereo video: frame pairs from two video files, with a frame offset for synchronisation.

:func:`flash_offset` finds the offset automatically from a flash (or any sudden brightening) that
both cameras saw: the frame with the largest rise of mean brightness in each video; imaging.audio
finds it from the two sound tracks instead, with the clocks' drift (:func:`audio_frame_map`).
:func:`extract_pairs` writes every ``step``-th left frame k and right frame k + offset (or
``frame_map(k)``: drift-corrected) as PNGs into ``out/left`` and ``out/right`` (names
``frame_000123.png`` after the LEFT frame number), which is a stereo set for imagesets.read_stereo_set.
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


def frame_rate(path) -> float:
    """Frames per second of a video, as its container states it."""
    import cv2

    cap = _open(path)
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS))
    finally:
        cap.release()
    if not fps > 0:
        raise VideoError(f"{path}: the video states no frame rate")
    return fps


def audio_frame_map(left_video, right_video, offset_s: float, drift_ppm: float = 0.0):
    """The frame map for :func:`extract_pairs` from a sound offset (s) and drift (ppm) of the right
    recording relative to the left one (imaging.audio.audio_drift): right frame of left frame k
    = round((k / fps_left * (1 + drift) + offset) * fps_right)."""
    from .audio import right_frames

    fps_left, fps_right = frame_rate(left_video), frame_rate(right_video)
    return lambda k: int(right_frames([k], fps_left, fps_right, offset_s, drift_ppm)[0])


class _Reader:
    """Frames of a video by increasing number, decoded in order (grab to skip), the last one kept
    (a drift-corrected map may pair two left frames with one right frame)."""

    def __init__(self, cap):
        self.cap, self.next, self.last = cap, 0, None

    def frame(self, j):
        if self.last is not None and j == self.next - 1:
            return self.last
        if j < self.next:
            raise VideoError(f"frame {j}: the frame map goes backwards (frame {self.next - 1} read already)")
        while self.next < j:
            if not self.cap.grab():
                return None
            self.next += 1
        ok, image = self.cap.read()
        self.next += 1
        self.last = image if ok else None
        return self.last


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
                  max_pairs: int | None = None, overwrite: bool = False, progress=None,
                  frame_map=None) -> list[str]:
    """Write frame pairs (left k, right k + ``offset``) for k = start, start + step, ... as PNGs
    into ``out``/left and ``out``/right; returns the names written. ``frame_map`` (a function of k
    giving the right frame number, non-decreasing: :func:`audio_frame_map`) replaces the constant
    offset, e.g. to follow the drift of the cameras' clocks."""
    import cv2

    if step < 1:
        raise VideoError(f"step: expected 1 or more frames, got {step}")
    if max_pairs is not None and max_pairs < 1:
        raise VideoError(f"max_pairs: expected 1 or more pairs (or none: every pair), got {max_pairs}")
    n_left, n_right = frame_count(left_video), frame_count(right_video)
    if frame_map is None:
        def frame_map(k):
            return k + offset
    # every step-th frame from the first left frame that has a partner
    first = next((k for k in range(max(start, 0), n_left) if 0 <= frame_map(k) < n_right), n_left)
    wanted = [k for k in range(first, n_left, step) if 0 <= frame_map(k) < n_right]
    if not wanted:
        what = f"offset {offset:+d}" if offset else "the frame map"
        raise VideoError(f"{what}: no frame pairs (left {n_left} frames, right {n_right} frames)")
    if max_pairs is not None:
        wanted = wanted[:max_pairs]
    out = Path(out)
    for side in ("left", "right"):
        prepare_output_folder(out / side)
    caps = [_open(left_video), _open(right_video)]
    # frames skipped by decoding (grab), not by seeking: seeking is only approximate with many codecs
    # and variable frame rates, and a pair must be the same moment
    readers = [_Reader(cap) for cap in caps]
    names = []
    try:
        for k in wanted:
            frames = [readers[0].frame(k), readers[1].frame(frame_map(k))]
            if any(f is None for f in frames):
                if not names:
                    raise VideoError("a video ended before the first frame pair")
                break  # a video ended before its stated frame count
            name = f"frame_{k:06d}.png"
            for side, frame in zip(("left", "right"), frames):
                _, data = cv2.imencode(".png", frame)
                with atomic_output_path(out / side / name, overwrite=overwrite) as tmp:
                    data.tofile(str(tmp))
            names.append(name)
            if progress is not None:
                progress(len(names), len(wanted), name)
    finally:
        for cap in caps:
            cap.release()
    return names
