"""The options several commands share, each declared once as an argparse parent parser.

A command's parser is built from parents (``parents=[...]``) in the order its options show in
``--help``; where commands word an option's help differently, the parent takes that help as an
argument. The command's own options go in a parent of their own made by :func:`parser`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import UWStereoError

RIG_HELP = "the underwater calibration (rig JSON)"
PATTERN_HELP = "pair files in one folder by globs, e.g. 'left*,right*'"
SET_HELP = "stereo set folder (left/ and right/, or one folder with --pattern)"


def parser() -> argparse.ArgumentParser:
    """An empty parent parser (no -h of its own)."""
    return argparse.ArgumentParser(add_help=False)


def command(sub, name: str, help: str, func, *parents: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The subcommand ``name`` of ``sub`` made of ``parents`` (in order), running ``func(args)``."""
    p = sub.add_parser(name, help=help, parents=list(parents))
    p.set_defaults(func=func)
    return p


def rig_file() -> argparse.ArgumentParser:
    """The positional rig JSON file."""
    p = parser()
    p.add_argument("rig", help="rig JSON file")
    return p


def rig(help: str = RIG_HELP) -> argparse.ArgumentParser:
    """``--rig``: the rig JSON file, required."""
    p = parser()
    p.add_argument("--rig", required=True, help=help)
    return p


def out(help: str, *, required: bool = True) -> argparse.ArgumentParser:
    """``--out``: where a command writes (a file or a folder, as ``help`` says)."""
    p = parser()
    p.add_argument("--out", required=required, help=help)
    return p


def overwrite(help: str) -> argparse.ArgumentParser:
    """``--overwrite``: replace earlier outputs instead of refusing them."""
    p = parser()
    p.add_argument("--overwrite", action="store_true", help=help)
    return p


def outputs(out_help: str, overwrite_help: str) -> list[argparse.ArgumentParser]:
    """``--out`` (required) then ``--overwrite``, the last options of most commands."""
    return [out(out_help), overwrite(overwrite_help)]


def processes() -> argparse.ArgumentParser:
    """``--processes``: target detection worker processes."""
    p = parser()
    p.add_argument("--processes", type=int, default=2, help="detection worker processes")
    return p


def pattern(help: str = PATTERN_HELP) -> argparse.ArgumentParser:
    """``--pattern LEFT_GLOB,RIGHT_GLOB``: a stereo set paired by file names in one folder."""
    p = parser()
    p.add_argument("--pattern", help=help)
    return p


def stereo_set(*, required: bool) -> list[argparse.ArgumentParser]:
    """``--set FOLDER`` then ``--pattern``."""
    p = parser()
    p.add_argument("--set", required=required, help=SET_HELP)
    return [p, pattern()]


def left_right(left_help: str, right_help: str, *, required: bool) -> argparse.ArgumentParser:
    """``--left`` and ``--right``: one file for each camera (images or videos, as the helps say)."""
    p = parser()
    p.add_argument("--left", required=required, help=left_help)
    p.add_argument("--right", required=required, help=right_help)
    return p


def depth_range(help: str) -> argparse.ArgumentParser:
    """``--range NEAR FAR``: the working distance range, metres from the left camera."""
    p = parser()
    p.add_argument("--range", type=float, nargs=2, default=[0.5, 4.0], metavar=("NEAR", "FAR"), help=help)
    return p


def pixel_sigma(help: str) -> argparse.ArgumentParser:
    """``--pixel-sigma``: the pixel noise of the matches or clicks (px)."""
    p = parser()
    p.add_argument("--pixel-sigma", type=float, default=0.3, help=help)
    return p


def water(temperature_c: float, salinity_psu: float, helps: tuple[str, str, str]) -> argparse.ArgumentParser:
    """``--temperature`` (degC), ``--salinity`` (psu) and ``--wavelength`` (nm, default 550) of the
    water index, with these defaults and ``helps`` (one for each, in that order)."""
    p = parser()
    for flag, default, text in zip(("--temperature", "--salinity", "--wavelength"),
                                   (temperature_c, salinity_psu, 550.0), helps):
        p.add_argument(flag, type=float, default=default, help=text)
    return p


def refuse_out_over_inputs(out, *inputs) -> None:
    """Before any work: the output ``out`` (a file or folder) is none of ``inputs`` (files or folders;
    None skipped) and not inside an input folder, where it would replace the input or become part of it."""
    if out is None:
        return
    try:
        target = Path(out).resolve()
    except (OSError, RuntimeError):  # a looping link: the output checks name it
        return
    for given in inputs:
        if given is None:
            continue
        try:
            source = Path(given).resolve()
        except (OSError, RuntimeError):
            continue
        if target == source:
            raise UWStereoError(f"{out}: the output is the input {given}; choose another output")
        if source.is_dir() and source in target.parents:
            raise UWStereoError(f"{out}: the output folder is inside the input folder {given}; choose a folder "
                                f"outside the inputs")
