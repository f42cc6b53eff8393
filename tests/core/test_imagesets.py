"""Stereo image sets on disk: both layouts, natural order, header sizes, and every error case."""

import cv2
import numpy as np
import pytest

from uw_stereo_addon import UWStereoError
from uw_stereo_addon.imaging.imagesets import ImageSetError, StereoSet, load_grey, pair_by_pattern, read_stereo_set


def _write(path, size=(64, 48), params=()):
    """A small random grey image of ``size`` (w, h) at ``path`` (format from the suffix, OpenCV
    encoder ``params``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.random.default_rng(len(path.name)).integers(0, 256, size[::-1], dtype=np.uint8)
    ok, data = cv2.imencode(path.suffix, image, list(params))
    assert ok
    path.write_bytes(data.tobytes())
    return path


def _stereo(tmp_path, names, size=(64, 48)):
    for name in names:
        _write(tmp_path / "left" / name, size)
        _write(tmp_path / "right" / name, size)
    return tmp_path


def test_left_right_layout_in_natural_order(tmp_path):
    _stereo(tmp_path, ["img10.png", "img2.png", "img1.png"])
    (tmp_path / "left" / "notes.txt").write_text("ignored")
    (tmp_path / "right" / ".hidden.png").write_text("ignored")
    (tmp_path / "left" / "sub").mkdir()
    s = read_stereo_set(tmp_path)
    assert isinstance(s, StereoSet) and len(s) == 3
    assert s.names == ("img1.png", "img2.png", "img10.png")
    assert s.left_paths == tuple(tmp_path / "left" / n for n in s.names)
    assert s.right_paths == tuple(tmp_path / "right" / n for n in s.names)
    assert s.image_size == (64, 48)


PROGRESSIVE = (cv2.IMWRITE_JPEG_PROGRESSIVE, 1)  # another JPEG frame header (SOF2)


@pytest.mark.parametrize("suffix, params", [(".png", ()), (".PNG", ()), (".jpg", ()), (".JPEG", ()),
                                            (".jpg", PROGRESSIVE), (".tif", ()), (".TIFF", ()), (".bmp", ())])
def test_every_suffix_and_its_size(tmp_path, suffix, params):
    for side in ("left", "right"):
        _write(tmp_path / side / f"a{suffix}", (37, 23), params)
    s = read_stereo_set(tmp_path)
    assert s.names == (f"a{suffix}",) and s.image_size == (37, 23)


def test_pair_by_pattern(tmp_path):
    for k in (1, 2, 10):
        _write(tmp_path / f"left{k:02d}.jpg")
        _write(tmp_path / f"right{k:02d}.jpg")
    (tmp_path / "SOURCE.md").write_text("not an image")
    s = pair_by_pattern(tmp_path)
    assert s.names == ("01.jpg", "02.jpg", "10.jpg")
    assert [p.name for p in s.left_paths] == ["left01.jpg", "left02.jpg", "left10.jpg"]
    assert [p.name for p in s.right_paths] == ["right01.jpg", "right02.jpg", "right10.jpg"]
    # literal tails are stripped too
    for k in (3, 4):
        _write(tmp_path / "tails" / f"{k:04d}_L.png")
        _write(tmp_path / "tails" / f"{k:04d}_R.png")
    s = pair_by_pattern(tmp_path / "tails", "*_L.png", "*_R.png")
    assert s.names == ("0003", "0004")


def test_missing_folders(tmp_path):
    with pytest.raises(ImageSetError, match="no such folder"):
        read_stereo_set(tmp_path / "nope")
    with pytest.raises(ImageSetError, match="no such folder"):
        pair_by_pattern(tmp_path / "nope")
    _write(tmp_path / "left" / "a.png")
    with pytest.raises(ImageSetError, match=r"right: no such folder.*left/ and right/"):
        read_stereo_set(tmp_path)
    (tmp_path / "left" / "a.png").unlink()
    (tmp_path / "left").rmdir()
    _write(tmp_path / "right" / "a.png")
    with pytest.raises(ImageSetError, match=r"left: no such folder"):
        read_stereo_set(tmp_path)


def test_empty_set_names_what_is_there(tmp_path):
    (tmp_path / "left").mkdir()
    (tmp_path / "right").mkdir()
    with pytest.raises(ImageSetError, match=r"no images \(\.png.*for left/ or right/$"):
        read_stereo_set(tmp_path)
    (tmp_path / "left" / "IMG_1.CR2").write_bytes(b"raw")
    with pytest.raises(ImageSetError, match=r"it holds 1 files \(IMG_1\.CR2\) of other kinds"):
        read_stereo_set(tmp_path)
    _write(tmp_path / "flat" / "L01.png")
    with pytest.raises(ImageSetError, match=r"no images .* for 'left\*' or 'right\*'; it holds 1 files \(L01.png\)"):
        pair_by_pattern(tmp_path / "flat")


def test_images_on_one_side_only(tmp_path):
    _stereo(tmp_path, ["a.png"])
    for k in range(7):
        _write(tmp_path / "left" / f"x{k}.png")
    with pytest.raises(ImageSetError, match=r"7 files \(x0.png, x1.png, x2.png, x3.png, x4.png, \.\.\.\) of left/ "
                                            r"have no partner in right/"):
        read_stereo_set(tmp_path)
    for k in range(7):
        (tmp_path / "left" / f"x{k}.png").unlink()
    _write(tmp_path / "right" / "b.png")
    with pytest.raises(ImageSetError, match=r"1 files \(b.png\) of right/ have no partner in left/"):
        read_stereo_set(tmp_path)
    _write(tmp_path / "flat" / "left1.png")
    _write(tmp_path / "flat" / "left2.png")
    _write(tmp_path / "flat" / "right1.png")
    with pytest.raises(ImageSetError, match=r"1 files \(left2.png\) of 'left\*' have no partner in 'right\*'"):
        pair_by_pattern(tmp_path / "flat")


def test_unreadable_images_are_named(tmp_path):
    _stereo(tmp_path, ["a.png", "b.png", "c.jpg"])
    (tmp_path / "left" / "b.png").write_text("not an image at all")
    good = (tmp_path / "right" / "c.jpg").read_bytes()
    (tmp_path / "right" / "c.jpg").write_bytes(good[:20])  # cut inside the JPEG header
    with pytest.raises(ImageSetError, match=r"2 files \(left/b.png, right/c.jpg\) are not readable images"):
        read_stereo_set(tmp_path)


@pytest.mark.parametrize("suffix, params", [(".png", ()), (".jpg", ()), (".jpg", PROGRESSIVE)])
def test_truncated_data_is_reported_when_loaded(tmp_path, suffix, params):
    # the size comes from the header (no decoding), so the set reads; loading the image names it
    path = _write(tmp_path / "left" / f"a{suffix}", (200, 100), params)
    _write(tmp_path / "right" / f"a{suffix}", (200, 100), params)
    path.write_bytes(path.read_bytes()[:len(path.read_bytes()) // 3])
    assert read_stereo_set(tmp_path).image_size == (200, 100)
    with pytest.raises(ImageSetError, match=rf"left/a{suffix}: not a readable image"):
        load_grey(path)


def test_empty_and_missing_files_are_not_images(tmp_path):
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ImageSetError, match="empty.png: not a readable image"):
        load_grey(tmp_path / "empty.png")
    with pytest.raises(ImageSetError, match="cannot read it"):
        load_grey(tmp_path / "missing.png")


def test_images_of_different_sizes(tmp_path):
    _stereo(tmp_path, ["a.png", "b.png"])
    _write(tmp_path / "right" / "b.png", (32, 24))
    with pytest.raises(ImageSetError, match=r"differ in size \(64x48 px: 3 images, e.g. left/a.png; "
                                            r"32x24 px: 1 images, e.g. right/b.png\)"):
        read_stereo_set(tmp_path)


def test_bad_patterns(tmp_path):
    _write(tmp_path / "left1.png")
    with pytest.raises(ImageSetError, match=r"left_glob '\*': needs a wildcard and literal text"):
        pair_by_pattern(tmp_path, "*", "right*")
    with pytest.raises(ImageSetError, match=r"right_glob 'right.png': needs a wildcard"):
        pair_by_pattern(tmp_path, "left*", "right.png")
    with pytest.raises(ImageSetError, match=r"left1.png\) match both 'left\*' and '\*.png'"):
        pair_by_pattern(tmp_path, "left*", "*.png")


def test_load_grey(tmp_path):
    colour = np.zeros((10, 20, 3), np.uint8)
    colour[..., 2] = 255  # red
    cv2.imwrite(str(tmp_path / "c.png"), colour)
    deep = np.full((10, 20), 65535, np.uint16)
    cv2.imwrite(str(tmp_path / "d.png"), deep)
    for name in ("c.png", "d.png"):
        grey = load_grey(tmp_path / name)
        assert grey.dtype == np.uint8 and grey.shape == (10, 20)
    assert load_grey(tmp_path / "d.png").max() == 255
    assert issubclass(ImageSetError, UWStereoError)
