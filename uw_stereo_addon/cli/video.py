"""``video-frames``: frame pairs of two synchronised videos (offset given, found from a flash, or
found from the sound tracks with the clocks' drift) -> a stereo set folder."""

from __future__ import annotations

from pathlib import Path

from . import options


def cmd_video_frames(args) -> int:
    from ..imaging.video import VideoError, extract_pairs, flash_offset
    from ..io.files import folder_transaction

    given = [name for name, on in (("--offset", args.offset is not None), ("--flash", args.flash),
                                   ("--audio", args.audio)) if on]
    if len(given) > 1:
        raise VideoError(f"{' and '.join(given)}: give one of them (ways to pair the frames of the two videos)")
    frame_map, offset = None, args.offset or 0
    if args.audio:
        from ..imaging.audio import sound_sync

        frame_map, msg = sound_sync(args.left, args.right, left_audio=args.left_audio, right_audio=args.right_audio,
                                    window_s=args.audio_window)
        print(msg, flush=True)
    else:
        offset = flash_offset(args.left, args.right) if args.flash else offset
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
    frames.add_argument("--offset", type=int, help="right frame number minus left frame number (default 0)")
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
