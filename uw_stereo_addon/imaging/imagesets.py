"""Stereo image sets on disk: which left image goes with which right image, and their size.

Two layouts:

- :func:`read_stereo_set`: ``FOLDER/left/`` and ``FOLDER/right/`` holding the same file names
  (what scripts/render_stereo_set.py writes: ``left/0001.png`` <-> ``right/0001.png``);
- :func:`pair_by_pattern`: one folder, the pair key being the file name without the literal head
  and tail of a glob (``left*`` and ``right*``: ``left01.jpg`` <-> ``right01.jpg``, key ``01.jpg``).

Images are files with the suffixes in :data:`IMAGE_SUFFIXES` (any case); other files, hidden
files and folders are ignored. Sizes come from the PNG or JPEG header where there is one (no
decoding), otherwise from decoding the image once; a file whose header is intact but whose data is
truncated is therefore only reported when it is loaded (:func:`load_grey`). Pair keys are in
natural order (``img2`` before ``img10``).

Pixels are the sensor's: the EXIF orientation tag is ignored (a camera turned on its side must
not turn into another camera with other intrinsics), see :func:`load_grey`.
"""

from __future__ import annotations

import fnmatch
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..geometry.camera import MAX_IMAGE_PIXELS

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
_SHOW = 5  # how many file names an error message lists
_JPEG_SOF = set(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # frame headers (not DHT, JPG, DAC)


class ImageSetError(UWStereoError, ValueError):
    """A stereo image set that is missing, incomplete, unreadable or of mixed image sizes."""


@dataclass(frozen=True, kw_only=True)
class StereoSet:
    """Pairs of images of one stereo rig, in natural order of their keys.

    :param names: the pair keys (P,): the common file name (left/right layout) or the file name
        without the glob's literal head and tail (one-folder layout).
    :param left_paths: the left images (P,), ``Path``.
    :param right_paths: the right images (P,), ``Path``.
    :param image_size: (width, height) px of every image.
    """

    names: tuple[str, ...]
    left_paths: tuple[Path, ...]
    right_paths: tuple[Path, ...]
    image_size: tuple[int, int]

    def __len__(self) -> int:
        return len(self.names)


def read_stereo_set(folder) -> StereoSet:
    """The set in ``folder/left/`` and ``folder/right/``, paired by identical file names."""
    folder = _existing_folder(folder)
    sides = []
    for side in ("left", "right"):
        sub = folder / side
        if not sub.is_dir():
            raise ImageSetError(f"{sub}: no such folder; a stereo set needs left/ and right/ subfolders "
                                f"with the same file names")
        sides.append({p.name: p for p in _images(sub)})
    return _pair(folder, *sides, ("left/", "right/"), [folder / "left", folder / "right"])


def pair_by_pattern(folder, left_glob: str = "left*", right_glob: str = "right*") -> StereoSet:
    """The set in one folder: left images match ``left_glob``, right ones ``right_glob`` (case
    sensitive, ``fnmatch`` syntax); a pair shares the part of the name that the wildcards match,
    e.g. ``left01.jpg`` <-> ``right01.jpg`` (key ``01.jpg``), or with ``*_L.png`` and ``*_R.png``,
    ``0001_L.png`` <-> ``0001_R.png`` (key ``0001``)."""
    folder = _existing_folder(folder)
    sides = []
    for name, glob in (("left_glob", left_glob), ("right_glob", right_glob)):
        head, tail = _literal_ends(glob)
        if head == glob or not (head or tail):
            raise ImageSetError(f"{name} {glob!r}: needs a wildcard and literal text before or after it "
                                f"(like 'left*' or '*_L.png'): the text tells the sides apart, the wildcard pairs them")
        sides.append({p.name[len(head):len(p.name) - len(tail)]: p for p in _images(folder)
                      if fnmatch.fnmatchcase(p.name, glob)})
    both = set(sides[0].values()) & set(sides[1].values())
    if both:
        raise ImageSetError(f"{folder}: {_list(sorted(p.name for p in both))} match both {left_glob!r} and "
                            f"{right_glob!r}; give patterns that tell left from right")
    return _pair(folder, *sides, (repr(left_glob), repr(right_glob)), [folder])


def open_stereo_set(folder, pattern: str | None = None) -> StereoSet:
    """The set in ``folder``: without ``pattern``, :func:`read_stereo_set` (``left/`` and ``right/``);
    with ``pattern`` ``"LEFT_GLOB,RIGHT_GLOB"`` (e.g. ``"left*,right*"``, as the CLI's ``--pattern``
    and the add-on's import field take it), :func:`pair_by_pattern` on the files of ``folder``."""
    if pattern:
        left_glob, _, right_glob = pattern.partition(",")
        return pair_by_pattern(folder, left_glob.strip(), right_glob.strip())
    return read_stereo_set(folder)


def output_stems(stereo_set: StereoSet) -> list[str]:
    """The file stem each pair's outputs are named by (``0000.png`` -> ``0000``), in pair order; an
    ImageSetError when two pairs would write the same output (``0000.png`` and ``0000.jpg``)."""
    stems, first = [], {}
    for name in stereo_set.names:
        stem = Path(name).stem
        if stem in first:
            raise ImageSetError(f"pairs {first[stem]} and {name} would both write outputs named {stem}: rename one "
                                f"of them (outputs are named by the file name without its extension)")
        first[stem] = name
        stems.append(stem)
    return stems


def load_grey(path) -> np.ndarray:
    """The image at ``path`` as 8-bit grey (H, W) uint8 (colour converted, 16 bits scaled down by
    OpenCV), EXIF orientation ignored. Raises :class:`ImageSetError` naming the file if it cannot
    be read or decoded."""
    import cv2

    return _decode(path, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)


def load_image(path) -> np.ndarray:
    """The image at ``path`` as stored (grey (H, W) or BGR(A) (H, W, C), 8 or 16 bits), EXIF
    orientation ignored; errors as :func:`load_grey`."""
    import cv2

    return _decode(path, cv2.IMREAD_UNCHANGED | cv2.IMREAD_IGNORE_ORIENTATION)


def single_pair(left_path, right_path) -> StereoSet:
    """A set of one pair: two image files of the same size (key: the left file's name)."""
    paths = [Path(left_path), Path(right_path)]
    sizes = []
    for p in paths:
        if not p.is_file():
            raise ImageSetError(f"{p}: no such image file")
        size = _image_size(p)
        if size is None:
            raise ImageSetError(f"{p}: not a readable image (truncated, damaged or not an image)")
        sizes.append(size)
    if sizes[0] != sizes[1]:
        raise ImageSetError(f"the pair differs in size: {paths[0].name} {sizes[0][0]}x{sizes[0][1]} px, "
                            f"{paths[1].name} {sizes[1][0]}x{sizes[1][1]} px")
    return StereoSet(names=(paths[0].name,), left_paths=(paths[0],), right_paths=(paths[1],), image_size=sizes[0])


def _decode(path, flags) -> np.ndarray:
    import cv2

    path = Path(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)  # not cv2.imread: it fails on non-ASCII paths on Windows
    except OSError as e:
        raise ImageSetError(f"{path}: cannot read it ({e.strerror or e})") from None
    damage = _png_damage(data)
    if damage:  # before OpenCV, which allocates what a chunk claims (gigabytes, seconds) before it fails
        raise ImageSetError(f"{path}: not a readable image ({damage}); replace or remove it")
    previous = cv2.setLogLevel(2)  # errors only: a damaged file is the ImageSetError below, not OpenCV's warnings
    try:
        image = cv2.imdecode(data, flags) if data.size else None
    except cv2.error as e:  # e.g. more pixels than OpenCV decodes (CV_IO_MAX_IMAGE_PIXELS)
        raise ImageSetError(f"{path}: OpenCV cannot decode it ({e.err})") from None
    finally:
        cv2.setLogLevel(previous)
    if image is None:
        raise ImageSetError(f"{path}: not a readable image (truncated, damaged or not an image); "
                            f"replace or remove it")
    return image


# ---------------------------------------------------------------------- helpers
def _png_damage(data: np.ndarray) -> str | None:
    """What is wrong with the chunks of a PNG (one claims more bytes than the file has left, or the
    file ends before IEND), None when they fit or the file is not a PNG."""
    if data[:8].tobytes() != b"\x89PNG\r\n\x1a\n":
        return None
    k, size = 8, len(data)
    while k + 8 <= size:
        length = int.from_bytes(data[k:k + 4].tobytes(), "big")
        kind = data[k + 4:k + 8].tobytes()
        if length > size - k - 12:
            return (f"its {kind.decode('latin-1')!r} chunk at byte {k} claims {length} bytes, the file has "
                    f"{max(size - k - 12, 0)} left: truncated or damaged")
        if kind == b"IEND":
            return None
        k += 12 + length
    return f"cut short at byte {k} of {size}, before its IEND chunk: truncated or damaged"


def _existing_folder(folder) -> Path:
    folder = Path(folder)
    if folder.is_dir():
        return folder
    if folder.is_symlink():
        try:
            target = folder.resolve(strict=True)
        except (RuntimeError, OSError):  # RuntimeError: Python 3.11's "Symlink loop"
            raise ImageSetError(f"{folder}: a symbolic link that loops or leads nowhere; point it at the image "
                                f"folder") from None
        raise ImageSetError(f"{folder}: a symbolic link to {target}, which is not a folder")
    if folder.exists():
        raise ImageSetError(f"{folder}: is a file, not a folder of images")
    raise ImageSetError(f"{folder}: no such folder")


def _images(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir()
            if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".") and p.is_file()]


def _literal_ends(glob: str) -> tuple[str, str]:
    """The text of ``glob`` before its first wildcard and after its last one (``*``, ``?``, ``[...]``)."""
    return re.match(r"[^*?[]*", glob).group(), re.search(r"[^*?\]]*$", glob).group()


def _natural_key(name: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)], name


def _list(names: list[str]) -> str:
    shown = ", ".join(names[:_SHOW])
    return f"{len(names)} files ({shown}{', ...' if len(names) > _SHOW else ''})"


def _pair(folder: Path, left: dict, right: dict, labels: tuple[str, str], searched: list[Path]) -> StereoSet:
    """The set from {key: path} of each side; ``labels`` name the sides, ``searched`` the folders
    whose other files an error lists."""
    if not left and not right:
        others = sorted(p.name for d in searched for p in d.iterdir() if p.is_file() and not p.name.startswith("."))
        found = f"; it holds {_list(others)} of other kinds" if others else ""
        raise ImageSetError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)}) for {labels[0]} or "
                            f"{labels[1]}{found}")
    for mine, theirs, label, other in ((left, right, labels[0], labels[1]), (right, left, labels[1], labels[0])):
        alone = sorted(set(mine) - set(theirs), key=_natural_key)
        if alone:
            raise ImageSetError(f"{folder}: {_list([mine[k].name for k in alone])} of {label} have no "
                                f"partner in {other}; every image needs one (remove them or add the missing ones)")
    names = sorted(left, key=_natural_key)
    paths = [left[k] for k in names] + [right[k] for k in names]
    sizes, unreadable = {}, []
    for p in paths:
        size = _image_size(p)
        if size is None:
            unreadable.append(p.relative_to(folder).as_posix())
        else:
            sizes.setdefault(size, []).append(p.relative_to(folder).as_posix())
    if unreadable:
        raise ImageSetError(f"{folder}: {_list(unreadable)} are not readable images (truncated, damaged or "
                            f"not images despite their suffix); replace or remove them")
    if len(sizes) > 1:
        each = "; ".join(f"{w}x{h} px: {len(v)} images, e.g. {v[0]}" for (w, h), v in sizes.items())
        raise ImageSetError(f"{folder}: the images differ in size ({each}); every image of a set must come "
                            f"from the rig's cameras at one resolution")
    return StereoSet(names=tuple(names), left_paths=tuple(left[k] for k in names),
                     right_paths=tuple(right[k] for k in names), image_size=next(iter(sizes)))


def _image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) px from the PNG/JPEG header, else by decoding; None if unreadable; an
    ImageSetError for a header with more than MAX_IMAGE_PIXELS (before anything decodes it)."""
    try:
        with open(path, "rb") as f:
            size = _header_size(f)
    except OSError:
        return None
    if size is not None and size[0] * size[1] > MAX_IMAGE_PIXELS:
        raise ImageSetError(f"{path}: its header says {size[0]}x{size[1]} px, more than the "
                            f"{MAX_IMAGE_PIXELS // 10**6} megapixels an image may have (damaged, or not a camera "
                            f"image)")
    if size is not None:
        return size
    try:
        h, w = load_grey(path).shape
    except ImageSetError:
        return None
    return w, h


def _header_size(f) -> tuple[int, int] | None:
    """(width, height) from a PNG IHDR or a JPEG frame header; None if the file is neither or the
    header is not where it should be (the caller then decodes the image)."""
    head = f.read(24)
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and len(head) == 24:
        w, h = struct.unpack(">II", head[16:24])
        return (w, h) if w and h else None
    if head[:2] != b"\xff\xd8":
        return None
    f.seek(2)
    while True:
        marker = f.read(2)
        if len(marker) < 2 or marker[0] != 0xFF:
            return None
        code = marker[1]
        while code == 0xFF:  # fill bytes before a marker
            code = (f.read(1) or b"\xd9")[0]
        if 0xD0 <= code <= 0xD7 or code == 0x01:  # markers without a length
            continue
        if code in (0xD9, 0xDA):  # end of image or start of scan before any frame header
            return None
        length = f.read(2)
        if len(length) < 2:
            return None
        if code in _JPEG_SOF:
            data = f.read(5)
            if len(data) < 5:
                return None
            h, w = struct.unpack(">HH", data[1:5])
            return (w, h) if w and h else None
        f.seek(struct.unpack(">H", length)[0] - 2, 1)
