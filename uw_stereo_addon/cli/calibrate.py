"""``calibrate``: in-air and underwater refractive calibration of a stereo rig from two stereo sets
(and baseline (c), self-calibration on a scene set), with its report."""

from __future__ import annotations

from pathlib import Path

from ..errors import UWStereoError
from . import options


def cmd_calibrate(args) -> int:
    from ..calibration.pipeline import calibrate_sets, write_outcome
    from ..calibration.refractive import HousingFacts
    from ..geometry.ports import water_index
    from ..imaging.imagesets import open_stereo_set
    from ..imaging.targets import parse_target
    from ..io.files import check_output_folder, folder_transaction

    if args.n_water is not None:
        n_water = args.n_water
    else:
        n_water = water_index(args.temperature, args.salinity, args.wavelength)
    guess = [v * 1e-3 for v in args.port_distance_mm]
    radii = [r * 1e-3 for r in args.dome_radius_mm] if args.dome_radius_mm else [None, None]
    if args.dome_radius_mm and args.shared_interface:
        raise UWStereoError("--dome-radius-mm and --shared-interface: a shared interface is flat (a tank wall); "
                            "give one of them")
    facts = tuple(HousingFacts(glass_thickness_m=t * 1e-3, n_glass=n, n_water=n_water, initial_distance_m=g,
                               dome_inner_radius_m=r)
                  for t, n, g, r in zip(args.glass_thickness_mm, args.n_glass, guess, radii))
    for side, f in zip(("left", "right"), facts):  # before detection: a bad housing fact names its side
        try:
            f.start_port()
        except UWStereoError as e:
            raise UWStereoError(f"{side} housing (--glass-thickness-mm, --n-glass, --port-distance-mm, "
                                f"--dome-radius-mm, --n-water): {e}") from None
    options.refuse_out_over_inputs(args.out, args.air, args.water, args.scene)
    target = parse_target(args.target)
    air_target = parse_target(args.air_target) if args.air_target else target
    air_set, water_set = open_stereo_set(args.air, args.pattern), open_stereo_set(args.water, args.pattern)
    print(f"in air: {len(air_set)} pairs, underwater: {len(water_set)} pairs, {air_set.image_size[0]}x"
          f"{air_set.image_size[1]} px, target {target.spec}, n_water {n_water:.5f}", flush=True)
    if (args.scene is None) != (args.baseline_mm is None):
        raise UWStereoError("baseline (c) needs both --scene (a stereo set of a textured scene) and --baseline-mm")
    scene_set = open_stereo_set(args.scene, args.pattern) if args.scene else None
    check_output_folder(args.out, args.overwrite, "calibrate")  # a file, an unwritable or used folder refused now, not after
    outcome = calibrate_sets(air_set, water_set, target, facts, air_target=air_target, estimate_water=args.estimate_water,
                             free_extrinsics=args.free_extrinsics, joint=not args.two_step,
                             processes=args.processes, scene_set=scene_set,
                             baseline_m=args.baseline_mm * 1e-3 if args.baseline_mm else None,
                             air_housings=args.air_housings, shared_interface=args.shared_interface)
    with folder_transaction(args.out, overwrite=args.overwrite, job="calibrate") as out:  # all files, or none
        write_outcome(outcome, out, facts)
    _print_outcome(outcome)
    print(f"wrote {Path(args.out) / 'rig.json'} and the report {Path(args.out) / 'report.md'} "
          f"({Path(args.out) / 'report.html'} with its pictures)")
    return 0


def _print_outcome(outcome) -> None:
    """The calibration's figures, mm and degrees."""
    r, a = outcome.refractive, outcome.air
    print(f"in air: RMS {a.rms_left_px:.3f} / {a.rms_right_px:.3f} px (left / right), baseline {a.baseline_m * 1e3:.2f} mm")
    base = f"; pinhole baseline (a): RMS {outcome.baseline.rms_stereo_px:.3f} px" if outcome.baseline else ""
    print(f"underwater: RMS {r.rms_px:.3f} px{base}")
    if outcome.selfcal is not None:
        c = outcome.selfcal
        print(f"self-calibration (c): {c.pairs_used} pairs, {c.points} scene points, RMS {c.rms_px:.3f} px, "
              f"f {c.parameters['left.f']:.1f} / {c.parameters['right.f']:.1f} px")
    print(f"  in-air views: {r.in_air_text()}")
    for line in r.housing_lines():
        print(line)
    if "n_water" in r.parameters:
        print(f"  n_water = {r.parameters['n_water'][0]:.5f} +- {r.parameters['n_water'][1]:.5f}")
    for w in r.warnings:
        print(f"warning: {w}")


def add_calibrate(sub) -> None:
    sets = options.parser()
    sets.add_argument("--air", required=True, help="in-air stereo set (folder with left/ and right/)")
    sets.add_argument("--water", required=True, help="underwater stereo set (folder with left/ and right/)")
    housing = options.parser()
    housing.add_argument("--target", required=True, help="target spec, e.g. chessboard:9x6:40")
    housing.add_argument("--air-target", help="the in-air set's target when it differs (e.g. a chessboard in air, a "
                                              "two-plane target underwater for a single-image calibration)")
    housing.add_argument("--glass-thickness-mm", type=float, nargs=2, required=True, metavar=("LEFT", "RIGHT"))
    housing.add_argument("--n-glass", type=float, nargs=2, required=True, metavar=("LEFT", "RIGHT"),
                         help="glass (or acrylic) index of each port")
    housing.add_argument("--port-distance-mm", type=float, nargs=2, default=[30.0, 30.0], metavar=("LEFT", "RIGHT"),
                         help="first guess of lens centre to inner glass (default 30 mm; any sensible value works)")
    housing.add_argument("--dome-radius-mm", type=float, nargs=2, metavar=("LEFT", "RIGHT"),
                         help="dome ports: the inner radius of each dome (mm); the glass thickness is then the "
                              "shell's, and the decentring (dome centre in the camera frame) is estimated")
    housing.add_argument("--shared-interface", action="store_true",
                         help="both cameras in air look through ONE flat interface (a tank or flume wall, a calm "
                              "water surface): its distance and tilt are estimated once (the LEFT values of the "
                              "glass options describe it)")
    housing.add_argument("--air-housings", action="store_true",
                         help="the in-air images were taken with the housings ON: model them through the ports "
                              "with air outside (default: taken without housings)")
    housing.add_argument("--n-water", type=float, help="water index (else from --temperature/--salinity/--wavelength)")
    water = options.water(15.0, 35.0, ("degC, for the water index", "psu, for the water index (0: fresh water)",
                                       "nm, for the water index"))
    method = options.parser()
    method.add_argument("--estimate-water", action="store_true", help="estimate the water index too")
    method.add_argument("--free-extrinsics", action="store_true",
                        help="re-estimate R, T underwater (when the cameras may have moved in their housings)")
    method.add_argument("--two-step", action="store_true",
                        help="keep the in-air calibration fixed underwater (the two-step method of [1], docs/references.md); default: adjust "
                             "intrinsics, extrinsics and housings jointly from the in-air and underwater images")
    method.add_argument("--scene", help="baseline (c): a stereo set of a textured scene underwater, for "
                                        "self-calibration (with --baseline-mm)")
    method.add_argument("--baseline-mm", type=float,
                        help="baseline (c): the measured distance between the camera centres")
    options.command(sub, "calibrate", "in-air + underwater refractive calibration of a stereo rig", cmd_calibrate,
                    sets, options.pattern("pair files in one folder by globs instead, e.g. 'left*,right*'"), housing,
                    water, method, options.processes(),
                    *options.outputs("output folder: rig.json, rig_opencv.yaml, report.*", "replace existing outputs"))
