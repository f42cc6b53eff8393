"""``python -m uw_stereo_addon``: the command line, uw_stereo_addon.cli."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
