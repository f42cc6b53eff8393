"""Synchronisation of two recordings from their sound tracks: offset and clock drift.

Both cameras hear the same sounds (a clap, a beep, the diver's voice, bubbles). :func:`audio_offset`
finds the delay of track b relative to track a from the cross-correlation of the two (band-passed)
sound tracks: first coarsely on their envelopes at 1 kHz over the whole tracks, which also gives the
confidence (the correlation peak over the highest peak elsewhere), then finely on the signals
themselves around it, to a fraction of a sample by a parabola through the peak.
:func:`audio_drift` measures that delay in windows along a long recording and fits a straight line
(robustly: Theil-Sen, then least squares on the windows that agree): the clocks of two cameras run at
slightly different rates (tens of ppm, i.e. tens of ms an hour), so one offset is not enough.

The model, with t_a and t_b the times of the same moment in the two recordings (seconds from the
start of each): ``t_b = t_a * (1 + drift) + offset``; :func:`right_frames` turns it into the frame
of the right video to pair with each left frame, with a the left camera's sound and b the right's.

Sound is read from WAV files (:func:`read_wav`). OpenCV's wheels for Linux and macOS cannot read the
audio stream of a video (opencv-python 4.11: the FFmpeg backend refuses CAP_PROP_AUDIO_STREAM), so
:func:`read_audio` tries it only for non-WAV files and otherwise says how to get a WAV (the camera's
own, or ``ffmpeg -i video.mp4 -vn -ac 1 audio.wav``). numpy and scipy only.
"""

from __future__ import annotations

from math import gcd
from pathlib import Path

import numpy as np

from .video import VideoError, audio_frame_map, frame_rate

ENVELOPE_RATE = 1000.0  # Hz: the envelope used for the coarse search and the confidence
MIN_CONFIDENCE = 2.0  # the correlation peak must be this many times the highest peak elsewhere
_EXCLUDE_S = 0.05  # around the envelope peak: what "elsewhere" leaves out (the peak's own width, echoes)
_FINE_MARGIN_S = 0.01  # the fine search on the signals: this far either side of the coarse offset
_FINE_MAX_S = 120.0  # audio_offset's fine search: at most this much of the recording (its middle)


# A sound track that cannot be read or used for synchronisation (silent, too short, no clear match):
# the video error (exported by the package), under a name that says where it came from.
AudioError = VideoError


# ---------------------------------------------------------------------------------------------- reading

def read_wav(path) -> tuple[np.ndarray, float]:
    """A WAV file as (mono float samples in [-1, 1], sample rate in Hz): the channels are averaged."""
    from scipy.io import wavfile

    try:
        rate, data = wavfile.read(str(path))
    except FileNotFoundError:
        raise AudioError(f"{path}: no such sound file") from None
    except (ValueError, OSError) as e:
        raise AudioError(f"{path}: cannot read it as a WAV file ({e})") from None
    data = np.asarray(data)
    if data.dtype == np.uint8:
        x = (data.astype(np.float64) - 128.0) / 128.0
    elif np.issubdtype(data.dtype, np.integer):
        x = data.astype(np.float64) / float(np.iinfo(data.dtype).max)
    else:
        x = data.astype(np.float64)
    if x.ndim == 2:
        x = x.mean(axis=1)
    return x, float(rate)


def _read_video_audio(path) -> tuple[np.ndarray, float]:
    """The first sound stream of a video through OpenCV, where the installed OpenCV can (Windows'
    Media Foundation backend can; the Linux and macOS wheels cannot)."""
    import cv2

    params = [cv2.CAP_PROP_AUDIO_STREAM, 0, cv2.CAP_PROP_VIDEO_STREAM, -1, cv2.CAP_PROP_AUDIO_DATA_DEPTH, cv2.CV_32F]
    try:
        cap = cv2.VideoCapture(str(path), cv2.CAP_ANY, params)
        opened = cap.isOpened()
    except cv2.error:
        opened = False
    if not opened:
        raise AudioError(f"{path}: this OpenCV cannot read the sound of a video; give the sound as a WAV file "
                         f"(the camera's own, or made with: ffmpeg -i {Path(path).name} -vn -ac 1 audio.wav)")
    try:
        base = int(cap.get(cv2.CAP_PROP_AUDIO_BASE_INDEX))
        channels = max(int(cap.get(cv2.CAP_PROP_AUDIO_TOTAL_CHANNELS)), 1)
        rate = float(cap.get(cv2.CAP_PROP_AUDIO_SAMPLES_PER_SECOND))
        chunks = []
        while cap.grab():
            parts = [cap.retrieve(None, base + c) for c in range(channels)]
            if all(ok for ok, _ in parts):
                chunks.append(np.mean([np.asarray(a, np.float64).ravel() for _, a in parts], axis=0))
    finally:
        cap.release()
    if not chunks or rate <= 0:
        raise AudioError(f"{path}: no sound stream found; give the sound as a WAV file")
    return np.concatenate(chunks), rate


def read_audio(path) -> tuple[np.ndarray, float]:
    """(mono float samples, rate) of a WAV file, or of a video's sound where OpenCV can read it."""
    path = Path(path)
    if path.suffix.lower() in (".wav", ".wave"):
        return read_wav(path)
    if not path.exists():
        raise AudioError(f"{path}: no such file")
    return _read_video_audio(path)


def common_rate(a, rate_a: float, b, rate_b: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Both tracks at one sample rate (the higher one): the other resampled (scipy resample_poly)."""
    from scipy.signal import resample_poly

    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if rate_a == rate_b:
        return a, b, float(rate_a)
    if rate_a != int(rate_a) or rate_b != int(rate_b) or rate_a <= 0 or rate_b <= 0:
        raise AudioError(f"sample rates {rate_a} and {rate_b} Hz: expected whole positive numbers")
    target = int(max(rate_a, rate_b))
    out = []
    for x, r in ((a, int(rate_a)), (b, int(rate_b))):
        g = gcd(target, r)
        out.append(x if r == target else resample_poly(x, target // g, r // g))
    return out[0], out[1], float(target)


# ------------------------------------------------------------------------------------------ estimation

def _bandpass(x, rate):
    from scipy.signal import butter, sosfiltfilt

    high = min(6000.0, 0.45 * rate)
    sos = butter(4, [100.0, high], btype="bandpass", fs=rate, output="sos")
    return sosfiltfilt(sos, x)


def _check_track(x, rate, name, min_s):
    x = np.asarray(x, np.float64)
    if x.ndim != 1:
        raise AudioError(f"{name}: expected a mono sound track (one dimension), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise AudioError(f"{name}: the sound track holds NaN or infinite samples")
    if len(x) < min_s * rate:
        raise AudioError(f"{name}: the sound track lasts {len(x) / rate:.2f} s, shorter than the {min_s:g} s needed")
    if np.sqrt(np.mean(x * x)) < 1e-5:
        raise AudioError(f"{name}: the sound track is silent (RMS level below 1e-5 of full scale); "
                         f"synchronise by the flash instead")
    return x


def _envelope(x, rate):
    block = max(round(rate / ENVELOPE_RATE), 1)
    n = len(x) // block
    env = np.abs(x[: n * block]).reshape(n, block).mean(axis=1)
    return env - env.mean(), rate / block


def _parabola(c, k):
    """Sub-sample position of the peak at index k of c: the vertex of the parabola through 3 points."""
    if k <= 0 or k >= len(c) - 1:
        return float(k)
    y0, y1, y2 = c[k - 1], c[k], c[k + 1]
    den = y0 - 2 * y1 + y2
    return float(k) if den == 0 else float(k + 0.5 * (y0 - y2) / den)


def _coarse(fa, fb, rate, max_offset_s):
    """Offset (s) of b relative to a from the envelope correlation, and its confidence."""
    from scipy.signal import correlate

    ea, env_rate = _envelope(fa, rate)
    eb, _ = _envelope(fb, rate)
    c = correlate(eb, ea, mode="full", method="fft")
    lags = np.arange(len(c)) - (len(ea) - 1)
    if max_offset_s is not None:
        keep = np.abs(lags) <= max_offset_s * env_rate
        c, lags = c[keep], lags[keep]
    k = int(np.argmax(c))
    peak = c[k]
    away = np.abs(lags - lags[k]) > _EXCLUDE_S * env_rate
    second = np.max(np.abs(c[away])) if np.any(away) else 0.0
    confidence = float(peak / second) if second > 0 else float("inf")
    return lags[k] / env_rate, confidence


def _fine(fa, fb, rate, guess_s, margin_s, a_range=None, stretch=1.0):
    """Offset (s) of b relative to a near ``guess_s`` from the correlation of the signals, to a
    fraction of a sample, over the part of a in ``a_range`` (sample indices; default: all of it that
    overlaps b). Returns (offset_s, correlation coefficient at the peak) or None without overlap.
    With ``stretch`` (1 + drift) the part of a is first resampled to b's clock, and the offset is
    that of its first sample (else: the mean offset over the part)."""
    from scipy.signal import correlate, resample

    d = round(guess_s * rate)
    m = int(np.ceil(margin_s * rate)) + 2
    i0, i1 = (0, len(fa)) if a_range is None else a_range
    i0 = max(i0, m - d, 0)
    i1 = min(i1, len(fb) - d - m, len(fa))
    if i1 - i0 < 64:
        return None
    seg_a = fa[i0:i1]
    n_b = i1 - i0
    if stretch != 1.0:
        n_b = round((i1 - i0) * stretch)
        seg_a = resample(seg_a, n_b)
        if i0 + d + n_b + m > len(fb):
            return None
    seg_b = fb[i0 + d - m: i0 + n_b + d + m]
    c = correlate(seg_b, seg_a, mode="valid", method="fft")  # c[j]: seg_a against b shifted by d - m + j
    k = int(np.argmax(np.abs(c)))
    sign = 1.0 if c[k] >= 0 else -1.0
    j = _parabola(sign * c, k)
    matched = seg_b[k: k + len(seg_a)]
    rho = float(abs(c[k]) / (np.linalg.norm(seg_a) * np.linalg.norm(matched) + 1e-300))
    return (d - m + j) / rate, rho


def match_confidence(a, b, rate: float, *, max_offset_s: float | None = None) -> tuple[float, float]:
    """(coarse offset of b relative to a in s, to about 1 ms; confidence) from the envelopes alone:
    cheap on long recordings. Confidence is the correlation peak over the highest peak elsewhere
    (more than 50 ms away): about 1 for unrelated tracks, above 2 for a clear match."""
    a = _check_track(a, rate, "track a", 0.5)
    b = _check_track(b, rate, "track b", 0.5)
    return _coarse(_bandpass(a, rate), _bandpass(b, rate), rate, max_offset_s)


def audio_offset(a, b, rate: float, *, max_offset_s: float | None = None,
                 min_confidence: float = MIN_CONFIDENCE) -> tuple[float, float]:
    """Delay of sound track b relative to track a (seconds; positive: a sound comes later in b) and
    the confidence (correlation peak over the highest peak elsewhere: 1 is no match at all).

    Both tracks are mono at ``rate`` Hz (see :func:`common_rate`). ``max_offset_s`` limits the search.
    Raises :class:`AudioError` for a silent track or no clear peak (confidence below ``min_confidence``).
    """
    a = _check_track(a, rate, "track a", 0.5)
    b = _check_track(b, rate, "track b", 0.5)
    fa, fb = _bandpass(a, rate), _bandpass(b, rate)
    coarse, confidence = _coarse(fa, fb, rate, max_offset_s)
    if confidence < min_confidence:
        raise AudioError(f"no clear match between the two sound tracks (confidence {confidence:.2f}, needs "
                         f"{min_confidence:g}): record a clap or a beep that both cameras hear, or synchronise "
                         f"by the flash")
    a_range = None
    if len(fa) > _FINE_MAX_S * rate:  # a long recording: the fine search on its middle (its clocks drift anyway)
        mid, half = len(fa) // 2, int(_FINE_MAX_S * rate / 2)
        a_range = (mid - half, mid + half)
    fine = _fine(fa, fb, rate, coarse, _FINE_MARGIN_S, a_range)
    if fine is None:
        raise AudioError(f"offset {coarse:+.3f} s: the two sound tracks do not overlap")
    return fine[0], confidence


def audio_drift(a, b, rate: float, *, window_s: float = 5.0, max_offset_s: float | None = None,
                max_drift_ppm: float = 300.0, min_windows: int = 3,
                min_confidence: float = MIN_CONFIDENCE) -> tuple[float, float, float]:
    """Offset at the start (s), clock drift (ppm) and residual (RMS, ms) of b relative to a, from the
    offsets measured in consecutive windows of ``window_s`` seconds along track a: ``t_b = t_a * (1 +
    drift) + offset``. Windows without a clear match (quiet parts) are left out; a robust straight-line
    fit leaves out windows that disagree (an echo, a knock heard by one camera only).

    Raises :class:`AudioError` for silent tracks, tracks shorter than ``min_windows`` windows, no clear
    match overall, or fewer than ``min_windows`` usable windows.
    """
    if not window_s > 0:
        raise AudioError(f"window_s: expected a positive number of seconds, got {window_s}")
    a = _check_track(a, rate, "track a", min_windows * window_s)
    b = _check_track(b, rate, "track b", min_windows * window_s)
    fa, fb = _bandpass(a, rate), _bandpass(b, rate)
    coarse, confidence = _coarse(fa, fb, rate, max_offset_s)
    if confidence < min_confidence:
        raise AudioError(f"no clear match between the two sound tracks (confidence {confidence:.2f}, needs "
                         f"{min_confidence:g}): record a clap or a beep that both cameras hear, or synchronise "
                         f"by the flash")
    w = round(window_s * rate)
    # the coarse offset holds on average over the tracks; along them the drift moves it by up to this
    margin = _FINE_MARGIN_S + max_drift_ppm * 1e-6 * len(fa) / rate
    d, m = round(coarse * rate), int(np.ceil(margin * rate)) + 2
    slope = 0.0
    for stretch in (None, "fit"):  # then again with the windows of a resampled to b's clock by the drift found
        if stretch == "fit":
            if abs(slope) < 20e-6:
                break  # a window's stretch is below a tenth of a sample's width at the band's top: no matter
            stretch = 1.0 + slope
        times, offsets = [], []
        for i0 in range(0, len(fa) - w + 1, w):
            if i0 + d - m < 0 or i0 + w + d + m > len(fb):
                continue  # this window of a is not wholly inside b
            got = _fine(fa, fb, rate, coarse, margin, (i0, i0 + w), stretch or 1.0)
            if got is None or got[1] < 0.05:
                continue  # no clear match here (quiet, or a sound one camera alone heard)
            times.append(i0 / rate if stretch else (i0 + w / 2) / rate)
            offsets.append(got[0])
        if len(times) < min_windows:
            raise AudioError(f"only {len(times)} windows of {window_s:g} s with a clear match of the two sound "
                             f"tracks (needs {min_windows}): a longer recording with sound both cameras hear, "
                             f"or the flash")
        slope, intercept, r = _robust_line(np.array(times), np.array(offsets))
    return float(intercept), float(slope * 1e6), float(np.sqrt(np.mean(r * r)) * 1e3)


def _robust_line(t, y):
    """(slope, intercept, residuals of the inliers): Theil-Sen, then least squares on the points within
    5 robust standard deviations (and 0.1 ms) of it."""
    from scipy.stats import theilslopes

    slope, intercept, _, _ = theilslopes(y, t)
    r = y - (intercept + slope * t)
    mad = 1.4826 * np.median(np.abs(r))
    keep = np.abs(r) <= max(5 * mad, 1e-4)
    if keep.sum() >= 2:
        slope, intercept = np.polyfit(t[keep], y[keep], 1)
    return slope, intercept, y[keep] - (intercept + slope * t[keep])


# ---------------------------------------------------------------------------------------------- frames

def right_frames(left_frames, fps_left: float, fps_right: float, offset_s: float, drift_ppm: float = 0.0):
    """Right-video frame number of each left frame number: round((t_left * (1 + drift) + offset) * fps_right)
    with t_left = k / fps_left (both sound tracks starting with their video's first frame)."""
    if not (fps_left > 0 and fps_right > 0):
        raise AudioError(f"frame rates {fps_left} and {fps_right}: expected positive numbers")
    k = np.asarray(left_frames, np.float64)
    t_right = k / fps_left * (1.0 + drift_ppm * 1e-6) + offset_s
    return np.round(t_right * fps_right).astype(np.int64)


def sound_sync(left_video, right_video, *, left_audio=None, right_audio=None, window_s: float = 5.0):
    """(frame map for video.extract_pairs, one line on what was found) from the two videos' sound
    (``left_audio`` / ``right_audio``: their WAV tracks, where the videos' own cannot be read): the
    offset and, on a recording of 3 windows of ``window_s`` or more, the clocks' drift."""
    a, rate_a = read_audio(left_audio or left_video)
    b, rate_b = read_audio(right_audio or right_video)
    a, b, rate = common_rate(a, rate_a, b, rate_b)
    _, confidence = match_confidence(a, b, rate)
    if min(len(a), len(b)) >= 3 * window_s * rate:
        offset_s, drift_ppm, residual_ms = audio_drift(a, b, rate, window_s=window_s)
        how = f"drift {drift_ppm:+.1f} ppm (residual {residual_ms:.3f} ms over windows of {window_s:g} s)"
    else:
        offset_s, confidence = audio_offset(a, b, rate)
        drift_ppm = 0.0
        how = f"drift not measured (recording shorter than 3 windows of {window_s:g} s)"
    fps_right = frame_rate(right_video)
    frame_map = audio_frame_map(left_video, right_video, offset_s, drift_ppm)
    return frame_map, (f"audio offset {offset_s * 1e3:+.2f} ms ({offset_s * fps_right:+.2f} frames of the right "
                       f"video), {how}, confidence {confidence:.1f}; frame offset {frame_map(0):+d} at the start")
