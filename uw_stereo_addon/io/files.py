"""Atomic file output: write to a temporary file beside the target, then rename over it; and the
output folders those files go into, made and checked before any work (:func:`prepare_output_folder`).

Nothing the user owns is replaced silently: an existing target is an error unless the caller
passes ``overwrite=True`` (which the UI and CLI only do when the user asked for it).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from ..errors import UWStereoError


class OutputExistsError(UWStereoError, FileExistsError):
    """The output file exists and overwriting was not requested."""


class OutputFolderError(UWStereoError):
    """An output folder that is a file, lies under a file, or cannot be made or written into."""


def prepare_output_folder(folder) -> Path:
    """Make the output folder ``folder`` (with its parents) unless it exists, and check that files
    can be written into it; returns it as a Path. Meant to be called before any long work, so that
    an unusable ``--out`` is refused at once: an :class:`OutputFolderError` naming the folder when
    it is a file, lies under a file, or cannot be made or written into (no permission, read-only
    disk). Nothing is left behind by the check (an unnamed temporary file where the system has them)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputFolderError(f"{folder}: is a file, not a folder; choose another output folder")
    blocking = next((p for p in folder.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise OutputFolderError(f"{folder}: cannot be made, {blocking} is a file; choose another output folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputFolderError(f"{folder}: cannot make the output folder ({e.strerror or e})") from None
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise OutputFolderError(f"{folder}: cannot write into the output folder ({e.strerror or e})") from None
    return folder


def check_output_file(path, overwrite: bool) -> None:
    """Before writing ``path``: an OutputExistsError if it exists (unless ``overwrite``), an error if
    its folder does not exist."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path}: already exists; choose another name or allow overwriting")
    if not path.parent.is_dir():
        raise UWStereoError(f"{path.parent}: the output folder does not exist")


@contextlib.contextmanager
def atomic_output_path(path, *, overwrite: bool = False):
    """Context manager yielding a temporary path (same folder, same suffix) to write; on success it
    is renamed onto ``path``, on error it is removed and ``path`` is untouched."""
    path = Path(path)
    check_output_file(path, overwrite)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    except OSError as e:
        raise UWStereoError(f"{path.parent}: cannot write there ({e.strerror})") from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise UWStereoError(f"{path}: cannot write it ({e.strerror})") from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`atomic_output_path`."""
    with atomic_output_path(path, overwrite=overwrite) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
