"""Atomic file output: write to a temporary file beside the target, then rename over it; the
output folders those files go into, made and checked before any work (:func:`prepare_output_folder`);
and whole output folders written as one step (:func:`folder_transaction`).

Nothing the user owns is replaced silently: an existing target is an error unless the caller
passes ``overwrite=True`` (which the UI and CLI only do when the user asked for it).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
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
        raise UWStereoError(f"{path.parent}: cannot write there ({e.strerror or e})") from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise UWStereoError(f"{path}: cannot write it ({e.strerror or e})") from None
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


MANIFEST = ".uw-stereo-output.json"  # marks a folder as a finished output of a uw-stereo job


@contextlib.contextmanager
def folder_transaction(out, *, overwrite: bool = False, job: str = ""):
    """Write the output folder ``out`` as one step. Yields a new temporary sibling folder
    (``.<name>.partial-<pid>``) to write everything into; when the block ends normally it becomes
    ``out`` (holding MANIFEST, which names ``job``), on an error or an interrupt it is removed and
    ``out`` is as it was. An earlier ``out`` is replaced only with ``overwrite``, only when it is a
    finished uw-stereo output (it holds MANIFEST: a folder of other files is never replaced) and
    only once the new one is complete: a kill at any moment leaves the old outputs or the new ones,
    never a mix. What a killed job left beside ``out`` is cleaned up (or put back) first.

    Checked at once, before the caller's work: ``out`` not a file, its parent writable, no earlier
    outputs unless ``overwrite``."""
    out = Path(out)
    parent, name = check_output_folder(out, overwrite, job)
    tmp = parent / f".{name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir()
    except OSError as e:
        raise OutputFolderError(f"{parent}: cannot write the output folder there ({e.strerror or e})") from None
    try:
        yield tmp
        atomic_write_text(tmp / MANIFEST, json.dumps({"kind": "uw_stereo.output", "job": job}) + "\n")
        if out.is_dir():  # set the old outputs aside, put the new ones in place, then drop the old
            old = parent / f".{name}.old-{os.getpid()}"
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise OutputFolderError(f"{out}: cannot put the outputs in place ({e.strerror or e}); the earlier outputs, "
                                f"if any, are kept") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def check_output_folder(out, overwrite: bool, job: str = "") -> tuple[Path, str]:
    """Before a job writes the folder ``out`` (:func:`folder_transaction`): its parent writable,
    ``out`` not a file, and empty or new, or (with ``overwrite``) a finished output of the same
    ``job`` (a calibration is never replaced by rectified images). What killed jobs left beside it
    is cleaned up first. Returns (parent, name)."""
    out = Path(out)
    name, parent = out.resolve().name, out.resolve().parent
    if not name:
        raise OutputFolderError(f"{out}: cannot be an output folder (a file-system root)")
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"{out}: is a file, not a folder; choose another output folder")
    parent = prepare_output_folder(parent)
    _recover(parent, name)
    if out.is_dir() and any(out.iterdir()):
        if not (out / MANIFEST).is_file():
            raise OutputExistsError(f"{out}: already exists and holds files that are not a finished uw-stereo "
                                    f"output ({MANIFEST} missing); nothing in it is replaced: choose a new or empty "
                                    f"folder, or delete it")
        try:
            earlier = json.loads((out / MANIFEST).read_text(encoding="utf-8")).get("job", "")
        except (OSError, ValueError, AttributeError):
            earlier = ""
        if job and earlier and earlier != job:
            raise OutputExistsError(f"{out}: already exists and holds the finished output of '{earlier}', not of '{job}'; "
                                    f"nothing in it is replaced: choose another folder")
        if not overwrite:
            raise OutputExistsError(f"{out}: already exists with earlier outputs; choose another folder or allow "
                                    f"overwriting")
    return parent, name


def _recover(parent: Path, name: str) -> None:
    """What killed jobs left beside ``parent/name``: partial folders of jobs no longer running are
    removed; an earlier output set aside during a replace is put back when the new one never took
    its place, else removed."""
    for leftover in parent.glob(f".{name}.partial-*"):
        if not _running(leftover.name.rsplit("-", 1)[-1]):
            shutil.rmtree(leftover, ignore_errors=True)
    for old in parent.glob(f".{name}.old-*"):
        if _running(old.name.rsplit("-", 1)[-1]):
            continue
        if (parent / name).exists():
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(old, parent / name)


def _running(pid: str) -> bool:
    """Whether the process ``pid`` (text) is alive (another job writing beside the same folder)."""
    if not pid.isdigit() or int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
