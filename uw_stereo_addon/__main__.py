"""``python -m uw_stereo_addon``: the command line, uw_stereo_addon.cli."""

from .cli import main
from .cli.signals import quiet_end

if __name__ == "__main__":
    code = main()
    quiet_end()  # the command is over: a late signal must not turn its result into a traceback
    raise SystemExit(code)
