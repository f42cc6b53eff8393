"""``video-frames``: frame pairs of two synchronised videos (offset given or found from a flash)
-> a stereo set folder."""

from __future__ import annotations

from pathlib import Path

from . import options


def cmd_video_frames(args) -> int:
    from ..imaging.video import extract_pairs, flash_offset
    from ..io.files import folder_transaction

    offset = flash_offset(args.left, args.right) if args.flash else args.offset
    print(f"frame offset {offset:+d}" + (" (found from the flash)" if args.flash else ""), flush=True)
    with folder_transaction(args.out, overwrite=args.overwrite, job="video-frames") as out:  # all pairs, or none
        names = extract_pairs(args.left, args.right, out, offset=offset, step=args.step, max_pairs=args.max_pairs)
    print(f"wrote {len(names)} frame pairs to {Path(args.out) / 'left'} and {Path(args.out) / 'right'}")
    return 0


def add_video_frames(sub) -> None:
    frames = options.parser()
    frames.add_argument("--offset", type=int, default=0, help="right frame number minus left frame number (default 0)")
    frames.add_argument("--flash", action="store_true", help="find the offset from a flash both cameras saw")
    frames.add_argument("--step", type=int, default=25, help="every Nth frame (default 25)")
    frames.add_argument("--max-pairs", type=int, help="stop after this many pairs")
    options.command(sub, "video-frames", "frame pairs of two synchronised videos -> a stereo set folder",
                    cmd_video_frames, options.left_right("left video file", "right video file", required=True), frames,
                    *options.outputs("output stereo set folder (left/, right/)", "replace existing frames"))
