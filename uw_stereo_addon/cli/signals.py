"""Ctrl-C and SIGTERM around a command, where main()'s own handling cannot reach: while the
interpreter imports the package (before main() starts) a signal ends the command at once with one
line, exit status 130 (nothing has been written yet); once main() has returned (the outputs are
written or given up) signals are ignored, so one arriving while the interpreter ends changes
neither the exit status nor what is printed."""

from __future__ import annotations

import os
import signal
import sys


def _stopped_while_starting(signum, frame):
    sys.stderr.write("interrupted: stopped while starting; nothing was written\n")
    sys.stderr.flush()
    os._exit(130)


def quiet_start() -> None:
    """Until main() installs its own: a signal ends the starting command quietly (exit 130)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stopped_while_starting)


def quiet_end() -> None:
    """After main(): signals ignored while the interpreter ends (Python leaves ignored ones so)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
