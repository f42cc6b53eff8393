"""Mutation score of the geometry and measurement core: how many deliberately broken versions of the
code (mutants: an operator flipped, a constant changed, a branch forced) the fast unit tests catch.

    .venv/bin/python scripts/mutation_score.py [--modules geometry measurement] [--skip ...] [--workers 2]

Runs mutmut (installed into this interpreter on first use: it is a tool of this script, not of the
product or its tests) in a scratch copy of the checkout's tracked files, so the checkout is never
touched, with the unit tests in UNIT_TESTS (and the real datasets of ../shared/data, as
scripts/test.sh sets them). Writes docs/mutation-score.md (the score per module and every surviving
mutant, named as ``mutmut show`` names them) and benchmarks/results/mutation_score.json. Not part
of CI: about 3 hours on 2 cores without SKIP (camera.py's mutants run most of the tests each);
measurement/photometric.py (the height fits, whose tests take some 20 s per mutant) adds about an
hour. ``--keep FOLDER`` on a folder of an earlier run continues it: mutmut keeps the results of
unchanged functions and tests again those that changed or that changed tests cover.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MUTMUT = "mutmut==3.10.0"
#: the fast unit tests of the geometry and measurement core (seconds each, no Blender, no renders)
UNIT_TESTS = ["tests/core/test_camera.py", "tests/core/test_refractive.py", "tests/core/test_ports.py",
              "tests/core/test_rig.py", "tests/core/test_housing.py", "tests/core/test_triangulation.py",
              "tests/core/test_measurement.py", "tests/core/test_photometric.py",
              "tests/core/test_field_dataset.py", "tests/core/test_glass_tank.py",
              "tests/core/test_geometry_contracts.py", "tests/core/test_click_contracts.py",
              "tests/core/test_detection_files.py", "tests/core/test_refraction_table.py",
              "tests/core/test_shape_errors.py", "tests/core/test_rig_file_messages.py"]
#: left out by default: data tables with no logic, and the module whose tests are too slow per mutant
SKIP = ["geometry/examples.py", "measurement/photometric.py"]
DOC = REPO / "docs" / "mutation-score.md"
RESULTS = REPO / "benchmarks" / "results" / "mutation_score.json"


def _ensure_mutmut() -> None:
    if importlib.util.find_spec("mutmut") is None:
        print(f"installing {MUTMUT} into {sys.prefix}", flush=True)
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check", MUTMUT],
                       check=True)


def _pattern(module: str) -> str:
    """"geometry" -> "uw_stereo_addon/geometry/*"; "measurement/clicks.py" stays a file."""
    return f"uw_stereo_addon/{module}" if module.endswith(".py") else f"uw_stereo_addon/{module}/*"


def _scratch_copy(dest: Path, modules: list[str], skip: list[str]) -> None:
    """The checkout's tracked files (as they are on disk) in ``dest``, with mutmut's configuration."""
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, check=True, capture_output=True).stdout
    for name in filter(None, tracked.decode().split("\0")):
        source = REPO / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    only = ", ".join(f'"{_pattern(m)}"' for m in modules)
    never = ", ".join(f'"{_pattern(m)}"' for m in skip)
    tests = ", ".join(f'"{t}"' for t in UNIT_TESTS)
    with open(dest / "pyproject.toml", "a", encoding="utf-8") as f:
        f.write(f'\n[tool.mutmut]\nsource_paths = ["uw_stereo_addon/"]\nonly_mutate = [{only}]\n'
                f'do_not_mutate = [{never}]\npytest_add_cli_args_test_selection = [{tests}]\n'
                f'also_copy = ["tests/", "sample_projects/", "pytest.ini"]\n')


def _statuses(work: Path) -> dict[str, dict[str, str]]:
    """module -> {mutant name: status} from mutmut's result files."""
    from mutmut.stats import status_by_exit_code

    by_module: dict[str, dict[str, str]] = defaultdict(dict)
    for meta in sorted((work / "mutants").rglob("*.py.meta")):
        module = meta.relative_to(work / "mutants").as_posix()[: -len(".py.meta")].replace("/", ".")
        for key, code in json.loads(meta.read_text())["exit_code_by_key"].items():
            by_module[module][key] = status_by_exit_code[code]
    return by_module


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, encoding="utf-8", suffix=".tmp") as f:
        f.write(text)
    os.replace(f.name, path)


def _report(by_module: dict[str, dict[str, str]], commit: str, skip: list[str]) -> tuple[str, dict]:
    rows, survivors = [], []
    for module, statuses in sorted(by_module.items()):
        counts = defaultdict(int)
        for status in statuses.values():
            counts[status] += 1
        total = len(statuses)
        crashed = counts["timeout"] + counts["segfault"]
        # 'suspicious': mutmut's in-process pytest call refused the mutant's test selection (exit 4, a
        # usage error, also without the mutant active): its tests never ran
        unrunnable = counts["suspicious"]
        rows.append({"module": module, "mutants": total - counts["not checked"] - unrunnable,
                     "not_run": counts["not checked"], "unrunnable": unrunnable,
                     "killed": counts["killed"] + crashed, "crashed": crashed, "survived": counts["survived"],
                     "no_tests": counts["no tests"]})
        survivors += [k for k, s in sorted(statuses.items()) if s in ("survived", "no tests")]
    total = sum(r["mutants"] for r in rows)
    killed = sum(r["killed"] for r in rows)
    not_run = sum(r["not_run"] for r in rows)
    unrunnable = sum(r["unrunnable"] for r in rows)
    score = killed / total if total else float("nan")
    lines = ["# Mutation score of the geometry and measurement core", "",
             f"_Written by `python scripts/mutation_score.py` on {datetime.date.today()} at commit {commit}._", "",
             f"**{killed} of {total} mutants killed: {100 * score:.1f} %** (mutmut 3.10; a mutant is killed when "
             f"a unit test fails, or when it makes the tests time out or crash the interpreter, counted under "
             f"'crashed'). Tests: {', '.join(UNIT_TESTS)}. Not mutated: {', '.join(skip) or 'nothing'}."
             + (f" **{unrunnable} mutants could not be run** ('suspicious' to mutmut: its in-process pytest call "
                f"refused their test selection as a usage error, exit 4; rerun alone, one of them failed the same "
                f"way before any mutant was active, so the selection, not the mutant, is at fault: probably test "
                f"ids that mutmut's cache kept from test files changed between the runs a continued run joins): "
                f"they are left out of the score, neither killed nor survived." if unrunnable else "")
             + (f" **{not_run} mutants were not run** (the run was stopped): the score is over those run." if not_run
                else ""), "",
             "| module | mutants run | killed | of them crashed | survived | no test | could not be run | not run "
             "| score |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        score = f"{100 * r['killed'] / r['mutants']:.1f} %" if r["mutants"] else "-"
        lines.append(f"| {r['module']} | {r['mutants']} | {r['killed']} | {r['crashed']} | {r['survived']} "
                     f"| {r['no_tests']} | {r['unrunnable']} | {r['not_run']} | {score} |")
    lines += ["", "Surviving mutants (`mutmut show NAME` in the scratch copy prints one; many are equivalent: "
              "they change nothing a caller can observe):", ""]
    lines += [f"- `{name}`" for name in survivors]
    data = {"commit": commit, "killed": killed, "total": total, "not_run": not_run, "unrunnable": unrunnable,
            "score": score, "modules": rows,
            "skipped": skip, "survivors": survivors}
    return "\n".join(lines) + "\n", data


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modules", nargs="+", default=["geometry", "measurement"],
                        help="packages or files of uw_stereo_addon to mutate (geometry, measurement/clicks.py)")
    parser.add_argument("--skip", nargs="*", default=SKIP, help=f"files or packages left out (default: {SKIP})")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--keep", type=Path, help="run in this folder and keep it (default: a temporary one)")
    parser.add_argument("--report", type=Path, metavar="FOLDER",
                        help="only write the report of a finished run kept in FOLDER (--keep)")
    args = parser.parse_args()
    _ensure_mutmut()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                           capture_output=True, text=True).stdout.strip()
    if args.report is not None:
        meta = json.loads((args.report / "report.json").read_text())
        text, data = _report(_statuses(args.report), meta["commit"], meta["skip"])
        return _publish(text, data)
    work = args.keep or Path(tempfile.mkdtemp(prefix="uwstereo-mutation-"))
    work.mkdir(parents=True, exist_ok=True)
    (work / "report.json").write_text(json.dumps({"commit": commit + ("+dirty" if dirty else ""), "skip": args.skip}))
    try:
        _scratch_copy(work, args.modules, args.skip)
        data = REPO.parent / "shared" / "data"
        if "UWSTEREO_REAL_DATA" not in os.environ and data.is_dir():
            os.environ["UWSTEREO_REAL_DATA"] = str(data)
        mutmut = [sys.executable, "-c", "import sys; from mutmut.__main__ import cli; sys.exit(cli())"]
        subprocess.run(mutmut + ["run", "--max-children", str(args.workers)], cwd=work, check=True)
        text, data = _report(_statuses(work), commit + ("+dirty" if dirty else ""), args.skip)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return _publish(text, data)


def _publish(text: str, data: dict) -> int:
    _write_atomic(DOC, text)
    _write_atomic(RESULTS, json.dumps(data, indent=1) + "\n")
    print(text.split("\n\n")[2])
    return 0


if __name__ == "__main__":
    sys.exit(main())
