"""Synchronisation from the sound tracks: a known offset (sub-sample) and clock drift (applied by
resampling) on synthesised recordings, refusals, and video-frames --audio end to end."""

import subprocess
import sys

import cv2
import numpy as np
import pytest
from scipy.io import wavfile
from scipy.signal import butter, resample, sosfiltfilt

from uw_stereo_addon.imaging.audio import (
    AudioError,
    audio_drift,
    audio_offset,
    common_rate,
    read_audio,
    read_wav,
    right_frames,
)

RATE = 48000
OFFSET = 0.1234  # s: 5923.2 samples at 48 kHz
DRIFT = 37e-6


def source(seconds, seed, rate=RATE):
    """Speech-like band-limited noise in bursts, plus clicks (a diver's voice, knocks, bubbles)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    sos = butter(4, [300, 3400], btype="bandpass", fs=rate, output="sos")
    gate = np.repeat(rng.random(n // 2400 + 1) < 0.5, 2400)[:n]
    x = sosfiltfilt(sos, rng.standard_normal(n)) * gate
    for c in rng.integers(0, n - 20, int(seconds)):
        x[c: c + 20] += rng.standard_normal(20) * 3
    return 0.1 * x


def delayed(s, offset_s, drift=0.0, rate=RATE):
    """b with t_b = t_a * (1 + drift) + offset: stretched by FFT resampling, delayed by a phase
    shift (any fraction of a sample); returns (b, the drift realised by the whole-sample length)."""
    m = round(len(s) * (1 + drift))
    b = resample(s, m) if m != len(s) else s.copy()
    b = np.concatenate([b, np.zeros(int(np.ceil(abs(offset_s) * rate)) + 1000)])
    f = np.fft.rfftfreq(len(b), 1 / rate)
    return np.fft.irfft(np.fft.rfft(b) * np.exp(-2j * np.pi * f * offset_s), len(b)), m / len(s) - 1


def noisy(x, level, seed):
    return x + level * np.random.default_rng(seed).standard_normal(len(x))


@pytest.fixture(scope="module")
def long_pair():
    s = source(40, 1)
    b, drift = delayed(s, OFFSET, DRIFT)
    return s, b, drift


@pytest.mark.parametrize("noise", [0.0, 0.02])
def test_offset_to_a_fraction_of_a_sample(noise):
    s = source(8, 2)
    b, _ = delayed(s, OFFSET)
    offset, confidence = audio_offset(noisy(s, noise, 3), noisy(b, noise, 4), RATE)
    assert abs(offset - OFFSET) < 1e-3  # the acceptance bound
    assert abs(offset - OFFSET) < 1e-6  # and a twentieth of a sample: whole samples alone are 4 us off here
    assert confidence > 3
    back, _ = audio_offset(b, s, RATE)  # the other way round: a negative delay
    assert abs(back + OFFSET) < 1e-6


@pytest.mark.parametrize("noise", [0.0, 0.02])
def test_drift_over_a_long_recording(long_pair, noise):
    s, b, drift = long_pair
    offset, drift_ppm, residual_ms = audio_drift(noisy(s, noise, 5), noisy(b, noise, 6), RATE, window_s=4.0)
    assert abs(offset - OFFSET) < 1e-3
    assert abs(drift_ppm - drift * 1e6) < 10  # the acceptance bound
    assert abs(drift_ppm - drift * 1e6) < 1
    assert residual_ms < 0.05


def test_different_sample_rates():
    s = source(6, 7)
    b, _ = delayed(s, OFFSET)
    b44 = resample(b, round(len(b) * 44100 / RATE))
    a, b2, rate = common_rate(s, RATE, b44, 44100)
    assert rate == RATE and abs(len(b2) - len(b)) <= 1
    offset, _ = audio_offset(a, b2, rate)
    assert abs(offset - OFFSET) < 1e-3


def test_refusals():
    s = source(13, 8)
    with pytest.raises(AudioError, match="silent.*flash"):
        audio_offset(s, np.zeros_like(s), RATE)
    with pytest.raises(AudioError, match="no clear match.*flash"):
        audio_offset(s, source(13, 9), RATE)  # an unrelated recording
    with pytest.raises(AudioError, match=r"lasts 13.00 s, shorter than the 15 s"):
        audio_drift(s, s, RATE, window_s=5.0)
    with pytest.raises(AudioError, match="NaN"):
        audio_offset(np.full(RATE, np.nan), s, RATE)


def test_read_wav_and_video_sound(tmp_path):
    stereo = (np.stack([np.linspace(-0.5, 0.5, 100)] * 2, axis=1) * 32767).astype(np.int16)
    wavfile.write(tmp_path / "a.wav", 44100, stereo)
    x, rate = read_wav(tmp_path / "a.wav")
    assert rate == 44100 and x.shape == (100,) and abs(x[0] + 0.5) < 1e-3
    with pytest.raises(AudioError, match="no such"):
        read_audio(tmp_path / "missing.wav")
    video = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (32, 24))
    writer.write(np.zeros((24, 32, 3), np.uint8))
    writer.release()
    try:
        read_audio(video)  # a video without sound; OpenCV's Linux wheels read no sound at all
    except AudioError as e:
        assert "WAV" in str(e)


def test_right_frames():
    k = np.array([0, 1000, 90000])
    assert list(right_frames(k, 25.0, 25.0, 0.136)) == [3, 1003, 90003]
    assert list(right_frames(k, 25.0, 25.0, 0.136, 37.0)) == [3, 1003, 90007]  # 37 ppm: 3.3 frames in an hour
    assert list(right_frames(k, 25.0, 50.0, 0.0)) == [0, 2000, 180000]


def write_numbered_video(path, frames, fps=25.0):
    """Frame j is grey level 20 + j (the frame's number, read back from its brightness)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (32, 24))
    assert writer.isOpened()
    for j in range(frames):
        writer.write(np.full((24, 32, 3), 20 + j, np.uint8))
    writer.release()
    return path


def test_cli_video_frames_audio(tmp_path):
    from conftest import REPO

    from uw_stereo_addon.imaging.imagesets import load_grey, read_stereo_set

    fps, frames, offset_frames, drift = 25.0, 200, 3.4, 1000e-6  # a large drift, to be seen in 200 frames
    s = source(frames / fps, 10)
    b, drift = delayed(s, offset_frames / fps, drift)
    wavfile.write(tmp_path / "L.wav", RATE, (s * 32767 / 0.5).clip(-32767, 32767).astype(np.int16))
    wavfile.write(tmp_path / "R.wav", RATE, (noisy(b, 0.01, 11)[: len(s)] * 32767 / 0.5).clip(-32767, 32767)
                  .astype(np.int16))
    left = write_numbered_video(tmp_path / "L.avi", frames)
    right = write_numbered_video(tmp_path / "R.avi", frames)
    run = [sys.executable, "-m", "uw_stereo_addon", "video-frames", "--left", str(left), "--right", str(right),
           "--audio", "--left-audio", str(tmp_path / "L.wav"), "--right-audio", str(tmp_path / "R.wav"),
           "--audio-window", "1", "--step", "7", "--out", str(tmp_path / "set")]
    out = subprocess.run(run, cwd=REPO, capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    import re

    found = re.search(r"audio offset ([-+.\d]+) ms .*drift ([-+.\d]+) ppm", out.stdout)
    assert found, out.stdout
    assert abs(float(found[1]) - 136.0) < 1 and abs(float(found[2]) - drift * 1e6) < 10, out.stdout
    st = read_stereo_set(tmp_path / "set")
    expected = right_frames(np.arange(frames), fps, fps, offset_frames / fps, drift * 1e6)
    assert expected[0] == 3 and expected[-1] - (frames - 1) == 4  # the drift moves the pairing by a frame
    pairs = 0
    for lp, rp in zip(st.left_paths, st.right_paths):
        k = int(lp.stem.split("_")[1])
        assert round(load_grey(lp).mean()) - 20 == k
        assert round(load_grey(rp).mean()) - 20 == expected[k], (k, expected[k])
        pairs += 1
    assert pairs == sum(expected[k] < frames for k in range(0, frames, 7)) > 20
    bad = subprocess.run(run[:-2] + ["--flash", "--out", str(tmp_path / "x")], cwd=REPO, capture_output=True,
                         text=True, check=False)
    assert bad.returncode == 2 and "give one of them" in bad.stderr
