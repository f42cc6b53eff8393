"""CSV tables of numbers, as the triangulate and measure commands read and write them."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from .files import atomic_write_text


class TableError(UWStereoError, ValueError):
    """A CSV file that is missing, lacks columns or holds something that is not a number."""


def read_text_table(path) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the CSV at ``path``: the cells as text, blank rows left out; a TableError
    names what is wrong (missing, not UTF-8, empty)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise TableError(f"{path}: cannot read it ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        why = "it is UTF-16" if e.object[:2] in (b"\xff\xfe", b"\xfe\xff") else f"byte {e.start} is not UTF-8"
        raise TableError(f"{path}: not UTF-8 text ({why}); save it as CSV in UTF-8") from None
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as e:
        raise TableError(f"{path}: not a CSV table ({e})") from None
    if not rows:
        raise TableError(f"{path}: empty; expected a header row")
    return [h.strip() for h in rows[0]], [r for r in rows[1:] if any(v.strip() for v in r)]


def read_columns(path, required: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The ``required`` columns (by header name) of the CSV at ``path`` as float arrays."""
    header, body = read_text_table(path)
    missing = [c for c in required if c not in header]
    if missing:
        raise TableError(f"{path}: no column {', '.join(missing)} in the header ({', '.join(header)}); "
                         f"expected {', '.join(required)}")
    if not body:
        raise TableError(f"{path}: a header but no rows")
    out = {}
    for c in required:
        k = header.index(c)
        values = []
        for line, r in enumerate(body, start=2):
            try:
                values.append(float(r[k]))
            except (IndexError, ValueError):
                raise TableError(f"{path}: line {line}, column {c}: not a number "
                                 f"({r[k] if k < len(r) else 'missing'!r})") from None
        out[c] = np.array(values)
        if not np.all(np.isfinite(out[c])):
            raise TableError(f"{path}: column {c} holds NaN or infinite values")
    return out


def write_table(path, columns: dict[str, np.ndarray], *, overwrite: bool = False) -> Path:
    """Write equal-length ``columns`` {name: values} as CSV (floats with 9 significant digits)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(columns)
    w.writerow(names)
    for row in zip(*(np.asarray(columns[n]) for n in names)):
        w.writerow([f"{v:.9g}" if isinstance(v, (float, np.floating)) else v for v in row])
    return atomic_write_text(path, buf.getvalue(), overwrite=overwrite)
