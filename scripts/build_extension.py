"""Build the uw_stereo Blender extension zip(s), bundling the Python wheels it needs.

Usage (any working directory; the Python 3.11 running this must have the ``bpy`` module):

    python scripts/build_extension.py                    # all platforms, one zip per platform
    python scripts/build_extension.py --platforms linux-x64 windows-x64
    python scripts/build_extension.py --no-split         # one zip holding every platform's wheels
    python scripts/build_extension.py --skip-missing     # drop a platform lacking a wheel, don't fail
    python scripts/build_extension.py --no-wheels        # universal zip, no wheels, no downloads
    python scripts/build_extension.py --output-dir DIR --cache-dir DIR   # defaults: dist/, wheels_cache/

It downloads the pinned wheels (requirements.txt, else DEFAULT_PINS; numpy never: Blender ships
it), stages the source in build/staging/<id> with the wheels listed in its blender_manifest.toml
(the repo's manifest is never touched), then runs validate and build of Blender's extension CLI
(shipped inside bpy).  Exit status: 0 on success, 1 with a one-line error.
"""

import argparse
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from fnmatch import fnmatchcase
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

# Used when requirements.txt does not exist.  Their only non-optional runtime dependency is numpy
# (Requires-Dist in the wheels' METADATA), so downloading with --no-deps bundles everything needed.
DEFAULT_PINS = {"opencv-python-headless": "4.11.0.86", "scipy": "1.17.1", "pycolmap": "4.2.1"}
# Pinned in requirements.txt but never bundled: Blender ships numpy; bpy and pytest are for tests.
NOT_BUNDLED = {"bpy", "numpy", "pytest"}

# Blender platform name -> pip --platform tags accepted for it.
PIP_PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64", "macosx_14_0_arm64"],
}

# Never staged, whatever the manifest says (same pattern syntax as paths_exclude_pattern).
ALWAYS_SKIPPED = ["/.git/", "/build/", "/dist/", "/wheels_cache/", "/wheels/", ".venv/", "__pycache__/"]

WHEELS_LINE = re.compile(r"^wheels\s*=\s*\[[^\]]*\][ \t]*(#.*)?\n?", re.MULTILINE)
PLATFORMS_LINE = re.compile(r"^platforms\s*=\s*\[[^\]]*\][ \t]*(#.*)?\n?", re.MULTILINE)


class BuildError(Exception):
    """A failure reported to the user as one line (exit status 1)."""


class MissingWheel(BuildError):
    """A pinned package has no wheel for one platform."""


def canonical(name: str) -> str:
    """Return the PEP 503 normalized form of a package name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_pins(requirements: Path) -> dict[str, str]:
    """Return {package: version} for the packages to bundle, from requirements.txt or DEFAULT_PINS."""
    if not requirements.exists():
        return dict(DEFAULT_PINS)
    pins = {}
    for raw in requirements.read_text(encoding="utf-8").splitlines():
        line = raw.split("#", 1)[0].split(";", 1)[0].strip()
        if not line or canonical(re.split(r"[\s\[<>=!~]", line, maxsplit=1)[0]) in NOT_BUNDLED:
            continue
        pin = re.fullmatch(r"([A-Za-z0-9._-]+)\s*==\s*(\S+)", line)
        if pin is None:
            raise BuildError(f"{requirements}: {raw.strip()!r} is not an exact 'name==version' pin")
        pins[pin[1]] = pin[2]
    return pins


def download_wheels(platform: str, pins: dict[str, str], cache: Path) -> list[Path]:
    """pip-download the pinned wheels for one Blender platform into cache/<platform>; return them."""
    dest = cache / platform
    tags = PIP_PLATFORM_TAGS[platform]
    cmd = [sys.executable, "-m", "pip", "download", "--only-binary=:all:", "--python-version", "3.11",
           "--implementation", "cp", "--abi", "cp311", "--no-deps", "-d", str(dest),
           "--find-links", str(dest)]  # the cached wheels satisfy the pins without the index (offline reruns)
    for tag in tags:
        cmd += ["--platform", tag]
    cmd += [f"{name}=={version}" for name, version in pins.items()]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        unreachable = re.search(r"NewConnectionError|Failed to establish a new connection|Could not fetch URL|"
                                r"Temporary failure in name resolution|ConnectTimeout|ReadTimeout", result.stderr)
        if unreachable:  # pip then also says "No matching distribution": not a missing wheel
            raise BuildError(f"pip download for {platform} could not reach the package index ({unreachable[0]});"
                             f" check the network, or put the pinned wheels in {dest}")
        missing = re.search(r"No matching distribution found for (\S+)", result.stderr)
        if missing:
            raise MissingWheel(f"no cp311 wheel of {missing[1]} for {platform} (tags: {', '.join(tags)})")
        last_line = (result.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise BuildError(f"pip download failed for {platform}: {last_line}")
    wheels = []
    for name, version in pins.items():
        found = [w for w in dest.glob("*.whl")
                 if canonical(w.name.split("-")[0]) == canonical(name) and w.name.split("-")[1] == version]
        if len(found) != 1:
            raise BuildError(f"expected one {name}=={version} wheel in {dest}, found {len(found)}"
                             " (delete the stale ones)")
        wheels.append(found[0])
    return wheels


def check_dependencies(wheels: list[Path], pins: dict[str, str]) -> None:
    """Fail if a bundled wheel requires (outside extras) a package that is neither bundled nor numpy."""
    provided = {canonical(name) for name in pins} | {"numpy"}
    for wheel in wheels:
        with zipfile.ZipFile(wheel) as archive:
            metadata_name = next(n for n in archive.namelist() if n.endswith(".dist-info/METADATA"))
            metadata = archive.read(metadata_name).decode("utf-8")
        for line in metadata.splitlines():
            if line.startswith("Requires-Dist:") and "extra ==" not in line:
                dependency = re.match(r"[A-Za-z0-9._-]+", line.split(":", 1)[1].strip())[0]
                if canonical(dependency) not in provided:
                    raise BuildError(f"{wheel.name} requires {dependency}, which is not bundled: pin it")


def is_excluded(rel: Path, is_dir: bool, patterns: list[str]) -> bool:
    """Match a repo-relative path: "/x" is anchored at the root, "x/" is a directory, else the name."""
    for pattern in patterns:
        if pattern.endswith("/"):
            if not is_dir:
                continue
            pattern = pattern.rstrip("/")
        if pattern.startswith("/"):
            if fnmatchcase(rel.as_posix(), pattern[1:]):
                return True
        elif fnmatchcase(rel.name, pattern):
            return True
    return False


def stage_source(staging: Path, patterns: list[str]) -> None:
    """Recreate staging as a copy of the repo tree without the excluded paths."""
    if staging.exists():
        shutil.rmtree(staging)

    def ignore(directory: str, names: list[str]) -> set[str]:
        """copytree callback: the names in directory to leave out."""
        base = Path(directory)
        return {n for n in names if is_excluded(base.relative_to(REPO) / n, (base / n).is_dir(), patterns)}

    shutil.copytree(REPO, staging, ignore=ignore)


def write_staged_manifest(manifest: Path, platforms: list[str], wheels: list[str]) -> None:
    """Put top-level `platforms` and then `wheels` (replacing any) before the first [table] of the
    staged manifest, where `platforms` was; with no platforms, drop both (a universal package)."""
    block = f"platforms = {json.dumps(platforms)}\nwheels = {json.dumps(wheels)}\n" if platforms else ""
    text = WHEELS_LINE.sub("", manifest.read_text(encoding="utf-8"))
    text, replaced = PLATFORMS_LINE.subn(lambda _: block, text, count=1)
    if not replaced and block:
        first_table = re.search(r"^\[", text, re.MULTILINE)
        cut = first_table.start() if first_table else len(text)
        text = text[:cut] + block + "\n" + text[cut:]
    staged = tomllib.loads(text)
    if staged.get("platforms", []) != platforms or staged.get("wheels", []) != wheels:
        raise BuildError(f"could not rewrite platforms/wheels in {manifest}")
    manifest.write_text(text, encoding="utf-8")


def find_blender_ext() -> Path:
    """Locate blender_ext.py inside the installed bpy package without importing bpy."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError(f"the bpy module is not installed for {sys.executable}")
    found = sorted(Path(spec.submodule_search_locations[0]).glob(
        "*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise BuildError(f"blender_ext.py not found under {spec.submodule_search_locations[0]}")
    return found[-1]


def run_blender_ext(cli: Path, *args: str) -> None:
    """Run one blender_ext sub-command; on failure show its output and raise."""
    result = subprocess.run([sys.executable, str(cli), *args], capture_output=True, text=True)
    if result.returncode != 0:
        sys.stderr.write(result.stdout + result.stderr)
        raise BuildError(f"blender_ext {args[0]} failed (its output is above)")


def collect_wheels(args: argparse.Namespace) -> dict[str, list[Path]]:
    """Download the pinned wheels for each selected platform; return {platform: wheels}."""
    pins = read_pins(REPO / "requirements.txt")
    wheels_by_platform = {}
    for platform in args.platforms:
        try:
            wheels_by_platform[platform] = download_wheels(platform, pins, args.cache_dir)
        except MissingWheel as error:
            if not args.skip_missing:
                raise
            print(f"warning: {error}; dropping {platform} from the build", file=sys.stderr)
            continue
        print(f"{platform}: " + ", ".join(w.name for w in wheels_by_platform[platform]))
    if not wheels_by_platform:
        raise BuildError("no platform left to build")
    check_dependencies([w for ws in wheels_by_platform.values() for w in ws], pins)
    return wheels_by_platform


def build(args: argparse.Namespace) -> None:
    """Download wheels, stage, validate and build; print the produced zips."""
    start = time.monotonic()
    try:
        manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise BuildError(f"cannot read {REPO / 'blender_manifest.toml'}: {error}") from None

    wheels_by_platform = {} if args.no_wheels else collect_wheels(args)
    patterns = ALWAYS_SKIPPED + manifest.get("build", {}).get("paths_exclude_pattern", [])
    for directory in (args.output_dir, args.cache_dir):
        if directory.is_relative_to(REPO) and directory != REPO:
            patterns.append(f"/{directory.relative_to(REPO).as_posix()}/")
    staging = REPO / "build" / "staging" / manifest["id"]
    stage_source(staging, patterns)

    wheels = {w.name: w for ws in wheels_by_platform.values() for w in ws}
    if wheels:
        (staging / "wheels").mkdir()
    for wheel in wheels.values():
        shutil.copy2(wheel, staging / "wheels" / wheel.name)
    write_staged_manifest(staging / "blender_manifest.toml", list(wheels_by_platform),
                          [f"./wheels/{name}" for name in wheels])

    cli = find_blender_ext()
    run_blender_ext(cli, "validate", str(staging))
    split = bool(wheels_by_platform) and not args.no_split
    args.output_dir.mkdir(parents=True, exist_ok=True)
    run_blender_ext(cli, "build", "--source-dir", str(staging), "--output-dir", str(args.output_dir),
                    *(["--split-platforms"] if split else []))

    stem = f"{manifest['id']}-{manifest['version']}"
    names = [f"{stem}-{p.replace('-', '_')}.zip" for p in wheels_by_platform] if split else [f"{stem}.zip"]
    for name in names:
        zip_path = args.output_dir / name
        size = zip_path.stat().st_size
        print(f"{zip_path}  {size / 1e6:.1f} MB ({size:,} bytes)")
    print(f"done in {time.monotonic() - start:.1f} s")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse the command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--platforms", nargs="+", choices=list(PIP_PLATFORM_TAGS),
                        default=list(PIP_PLATFORM_TAGS), help="Blender platforms to build for (default: all)")
    parser.add_argument("--no-split", action="store_true", help="one zip for all platforms")
    parser.add_argument("--no-wheels", action="store_true", help="universal zip without wheels")
    parser.add_argument("--skip-missing", action="store_true",
                        help="drop a platform that lacks a wheel instead of failing")
    parser.add_argument("--output-dir", type=Path, default=REPO / "dist", help="default: <repo>/dist")
    parser.add_argument("--cache-dir", type=Path, default=REPO / "wheels_cache",
                        help="wheel download cache (default: <repo>/wheels_cache)")
    args = parser.parse_args(argv)
    args.output_dir, args.cache_dir = args.output_dir.resolve(), args.cache_dir.resolve()
    return args


def main(argv: list[str] | None = None) -> int:
    """Entry point: build and return the exit status."""
    try:
        build(parse_args(argv))
    except BuildError as error:
        print(f"build_extension: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
