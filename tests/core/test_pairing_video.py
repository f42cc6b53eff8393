"""Pairing by index and by EXIF time, and stereo video frame pairs with a flash-found offset."""

import struct
import time
from datetime import datetime

import cv2
import numpy as np
import pytest

from uw_stereo_addon.imaging.imagesets import ImageSetError, read_stereo_set
from uw_stereo_addon.imaging.pairing import exif_time, pair_by_index, pair_by_time
from uw_stereo_addon.imaging.video import VideoError, extract_pairs, flash_offset
from uw_stereo_addon.rectification.images import write_image


def jpeg_with_time(path, stamp: float, image=None):
    """A JPEG whose EXIF holds DateTimeOriginal and SubSecTimeOriginal of ``stamp`` (local time)."""
    image = np.zeros((8, 8), np.uint8) if image is None else image
    jpeg = cv2.imencode(".jpg", image)[1].tobytes()
    when = datetime.fromtimestamp(stamp)
    text = when.strftime("%Y:%m:%d %H:%M:%S").encode() + b"\x00"
    sub = f"{int(round((stamp % 1) * 1000)):03d}".encode() + b"\x00"
    # TIFF: header, IFD0 (1 entry: Exif IFD pointer), Exif IFD (2 entries), then the date string
    ifd0, exif = 8, 8 + 2 + 12 + 4
    date_at = exif + 2 + 2 * 12 + 4
    tiff = b"II*\x00" + struct.pack("<I", ifd0)
    tiff += struct.pack("<H", 1) + struct.pack("<HHII", 0x8769, 4, 1, exif) + struct.pack("<I", 0)
    tiff += struct.pack("<H", 2) + struct.pack("<HHII", 0x9003, 2, len(text), date_at)
    tiff += struct.pack("<HHI", 0x9291, 2, len(sub)) + sub.ljust(4, b"\x00") + struct.pack("<I", 0)
    tiff += text
    app1 = b"Exif\x00\x00" + tiff
    path.write_bytes(jpeg[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + jpeg[2:])
    return path


def test_exif_time_round_trip(tmp_path):
    stamp = time.mktime((2026, 7, 1, 10, 20, 30, 0, 0, -1)) + 0.25
    assert exif_time(jpeg_with_time(tmp_path / "a.jpg", stamp)) == pytest.approx(stamp, abs=1e-6)
    write_image(tmp_path / "b.png", np.zeros((4, 4), np.uint8))
    assert exif_time(tmp_path / "b.png") is None


def test_pair_by_time_with_clock_offset(tmp_path):
    t0 = time.mktime((2026, 7, 1, 10, 0, 0, 0, 0, -1))
    (tmp_path / "L").mkdir()
    (tmp_path / "R").mkdir()
    for k in range(6):
        jpeg_with_time(tmp_path / "L" / f"GOPR{k:04d}.jpg", t0 + 2.0 * k)
    for k in range(6):
        if k != 3:  # the right camera missed one shot
            jpeg_with_time(tmp_path / "R" / f"IMG_{100 + k}.jpg", t0 + 2.0 * k + 7.05)  # its clock is 7 s ahead
    jpeg_with_time(tmp_path / "R" / "IMG_999.jpg", t0 + 60.0)  # a stray shot
    pairs, unpaired = pair_by_time(tmp_path / "L", tmp_path / "R", tolerance_s=0.2)
    assert len(pairs) == 5
    assert [p.name for p in pairs.left_paths] == [f"GOPR{k:04d}.jpg" for k in (0, 1, 2, 4, 5)]
    assert [p.name for p in pairs.right_paths] == [f"IMG_{100 + k}.jpg" for k in (0, 1, 2, 4, 5)]
    assert any(u.startswith("GOPR0003.jpg") for u in unpaired) and any(u.startswith("IMG_999.jpg") for u in unpaired)
    with pytest.raises(ImageSetError, match="no image pairs within"):
        pair_by_time(tmp_path / "L", tmp_path / "R", clock_offset_s=30.0)


def test_pair_by_index(tmp_path):
    for side, names in (("a", ["x1.png", "x2.png", "x10.png"]), ("b", ["DSC_7.png", "DSC_8.png", "DSC_9.png"])):
        (tmp_path / side).mkdir()
        for n in names:
            write_image(tmp_path / side / n, np.zeros((4, 6), np.uint8))
    s = pair_by_index(tmp_path / "a", tmp_path / "b")
    assert [p.name for p in s.left_paths] == ["x1.png", "x2.png", "x10.png"]
    assert [p.name for p in s.right_paths] == ["DSC_7.png", "DSC_8.png", "DSC_9.png"]
    write_image(tmp_path / "b" / "DSC_10.png", np.zeros((4, 6), np.uint8))
    with pytest.raises(ImageSetError, match=r"extra ones are 1 files \(DSC_10.png\)"):
        pair_by_index(tmp_path / "a", tmp_path / "b")


def test_pairing_500_pairs_takes_seconds(tmp_path):
    data = cv2.imencode(".png", np.zeros((1200, 1600), np.uint8))[1]
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        for k in range(500):
            data.tofile(str(tmp_path / side / f"{k:04d}.png"))
    t0 = time.perf_counter()
    s = read_stereo_set(tmp_path)
    pair_by_index(tmp_path / "left", tmp_path / "right")
    assert len(s) == 500 and s.image_size == (1600, 1200)
    assert time.perf_counter() - t0 < 30  # a generous bound on a correctness test: headers only, no decoding


def write_video(path, flash_at, frames=30):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 48))
    assert writer.isOpened()
    for k in range(frames):
        value = 200 if flash_at <= k < flash_at + 2 else 20 + (k % 3)
        frame = np.full((48, 64, 3), value, np.uint8)
        cv2.putText(frame, str(k), (5, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
        writer.write(frame)
    writer.release()
    return path


def test_video_pairs_with_flash_offset(tmp_path):
    left = write_video(tmp_path / "left.avi", flash_at=10)
    right = write_video(tmp_path / "right.avi", flash_at=13)
    offset = flash_offset(left, right)
    assert offset == 3
    names = extract_pairs(left, right, tmp_path / "set", offset=offset, step=5)
    assert names == [f"frame_{k:06d}.png" for k in (0, 5, 10, 15, 20, 25)]
    s = read_stereo_set(tmp_path / "set")
    assert len(s) == 6 and s.image_size == (64, 48)
    # the flash frame of the left video pairs with the flash frame of the right one
    from uw_stereo_addon.imaging.imagesets import load_grey

    assert load_grey(s.left_paths[2]).mean() > 100 and load_grey(s.right_paths[2]).mean() > 100
    with pytest.raises(VideoError, match="cannot open"):
        flash_offset(tmp_path / "missing.avi", right)
    with pytest.raises(VideoError, match="no frame pairs"):
        extract_pairs(left, right, tmp_path / "x", offset=40)
    dark = write_video(tmp_path / "dark.avi", flash_at=100)
    with pytest.raises(VideoError, match="no flash found"):
        flash_offset(dark, right)


def test_cli_video_frames(tmp_path):
    import subprocess
    import sys

    from conftest import REPO

    left = write_video(tmp_path / "left.avi", flash_at=8)
    right = write_video(tmp_path / "right.avi", flash_at=6)
    run = [sys.executable, "-m", "uw_stereo_addon", "video-frames", "--left", str(left), "--right", str(right),
           "--flash", "--step", "10", "--out", str(tmp_path / "set")]
    out = subprocess.run(run, cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "frame offset -2" in out.stdout and len(read_stereo_set(tmp_path / "set")) == 3
    again = subprocess.run(run, cwd=REPO, capture_output=True, text=True)
    assert again.returncode == 2 and "already exists" in again.stderr


def test_pair_by_time_assigns_the_closest_pairs_first(tmp_path):
    t0 = time.mktime((2026, 7, 1, 10, 0, 0, 0, 0, -1))
    (tmp_path / "L").mkdir()
    (tmp_path / "R").mkdir()
    # left a (t0 + 0.15) comes first by name but its nearest right image belongs to b (t0 + 0.01)
    jpeg_with_time(tmp_path / "L" / "a.jpg", t0 + 0.15)
    jpeg_with_time(tmp_path / "L" / "b.jpg", t0 + 0.01)
    jpeg_with_time(tmp_path / "R" / "r1.jpg", t0 + 0.0)
    jpeg_with_time(tmp_path / "R" / "r2.jpg", t0 + 0.3)
    pairs, unpaired = pair_by_time(tmp_path / "L", tmp_path / "R", tolerance_s=0.2, clock_offset_s=0.0)
    assert {(a.name, b.name) for a, b in zip(pairs.left_paths, pairs.right_paths)} == {("a.jpg", "r2.jpg"),
                                                                                        ("b.jpg", "r1.jpg")}
    assert unpaired == []
