"""Reading a JSON settings file (project.json, survey.json, a design, a COCO file) with one clear
error for each way it can fail: missing, unreadable, not UTF-8, not JSON, a number too long for a
float, nesting too deep."""

from __future__ import annotations

import json
from pathlib import Path


def read_json(path, error: type[Exception], *, what: str = "JSON file"):
    """The parsed contents of ``path`` (UTF-8, a BOM allowed), or ``error`` naming the file and why
    it cannot be read as a ``what``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not UTF-8 text; is this a {what}?") from None
    except OSError as e:
        raise error(f"{path}: cannot read it ({e.strerror or e})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{path}: not a {what}: not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None
    except ValueError as e:  # an integer of thousands of digits (Python's int_max_str_digits)
        raise error(f"{path}: not a {what} ({e})") from None
    except RecursionError:
        raise error(f"{path}: not a {what} (lists or objects nested too deeply)") from None
