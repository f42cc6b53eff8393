"""``video-frames``: frame pairs of two synchronised videos (offset given, found from a flash, or
found from the sound tracks with the clocks' drift) -> a stereo set folder."""

from __future__ import annotations

from pathlib import Path

from . import options


def _audio_sync(args):
    """(frame map, message) from the two sound tracks: offset and, on a long enough recording, drift."""
    from ..imaging.audio import audio_drift, audio_offset, common_rate, match_confidence, read_audio
    from ..imaging.video import audio_frame_map, frame_rate

    a, rate_a = read_audio(args.left_audio or args.left)
    b, rate_b = read_audio(args.right_audio or args.right)
    a, b, rate = common_rate(a, rate_a, b, rate_b)
    window = args.audio_window
    _, confidence = match_confidence(a, b, rate)
    if min(len(a), len(b)) >= 3 * window * rate:
        offset_s, drift_ppm, residual_ms = audio_drift(a, b, rate, window_s=window)
        how = f"drift {drift_ppm:+.1f} ppm (residual {residual_ms:.3f} ms over windows of {window:g} s)"
    else:
        offset_s, confidence = audio_offset(a, b, rate)
        drift_ppm = 0.0
        how = f"drift not measured (recording shorter than 3 windows of {window:g} s)"
    fps_right = frame_rate(args.right)
    frame_map = audio_frame_map(args.left, args.right, offset_s, drift_ppm)
    msg = (f"audio offset {offset_s * 1e3:+.2f} ms ({offset_s * fps_right:+.2f} frames of the right video), "
           f"{how}, confidence {confidence:.1f}; frame offset {frame_map(0):+d} at the start")
    return frame_map, msg


def cmd_video_frames(args) -> int:
    from ..imaging.video import VideoError, extract_pairs, flash_offset
    from ..io.files import folder_transaction

    if args.flash and args.audio:
        raise VideoError("--flash and --audio: give one of them (two ways to find the same offset)")
    frame_map, offset = None, args.offset
    if args.audio:
        frame_map, msg = _audio_sync(args)
        print(msg, flush=True)
    else:
        offset = flash_offset(args.left, args.right) if args.flash else args.offset
        print(f"frame offset {offset:+d}" + (" (found from the flash)" if args.flash else ""), flush=True)
    with folder_transaction(args.out, overwrite=args.overwrite, job="video-frames") as out:  # all pairs, or none
        names = extract_pairs(args.left, args.right, out, offset=offset, step=args.step, max_pairs=args.max_pairs,
                              frame_map=frame_map)
    if frame_map is not None and names:
        last = int(names[-1][6:12])
        print(f"frame offset {frame_map(last) - last:+d} at left frame {last} (drift-corrected)")
    print(f"wrote {len(names)} frame pairs to {Path(args.out) / 'left'} and {Path(args.out) / 'right'}")
    return 0


def add_video_frames(sub) -> None:
    frames = options.parser()
    frames.add_argument("--offset", type=int, default=0, help="right frame number minus left frame number (default 0)")
    frames.add_argument("--flash", action="store_true", help="find the offset from a flash both cameras saw")
    frames.add_argument("--audio", action="store_true",
                        help="find the offset and the clocks' drift from the two sound tracks (see docs/video-sync.md)")
    frames.add_argument("--left-audio", help="with --audio: the left camera's sound as a WAV file "
                        "(e.g. ffmpeg -i L.mp4 -vn -ac 1 L.wav); default: read from the video where OpenCV can")
    frames.add_argument("--right-audio", help="with --audio: the right camera's sound as a WAV file")
    frames.add_argument("--audio-window", type=float, default=5.0,
                        help="with --audio: seconds of sound per drift measurement (default 5)")
    frames.add_argument("--step", type=int, default=25, help="every Nth frame (default 25)")
    frames.add_argument("--max-pairs", type=int, help="stop after this many pairs")
    options.command(sub, "video-frames", "frame pairs of two synchronised videos -> a stereo set folder",
                    cmd_video_frames, options.left_right("left video file", "right video file", required=True), frames,
                    *options.outputs("output stereo set folder (left/, right/)", "replace existing frames"))
