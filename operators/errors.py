"""Errors in the bpy layer: its own error class, and the one way an operator reports an error
(:func:`reports_errors`: the core's UWStereoError becomes the operator's error report)."""

import functools
import os
import tempfile
import traceback

from ..uw_stereo_addon import UWStereoError


class RigBuildError(UWStereoError):
    """The rig cannot be represented in Blender, or the scene already holds one."""


def reports_errors(method=None, *, also: tuple = (), prefix: str = "", failed=frozenset({'CANCELLED'})):
    """Decorator of an operator's method (``execute``, ``invoke``, ``modal``, ``done``...): a
    UWStereoError, or an exception of a type in ``also``, raised in it is reported as an error
    (``prefix`` + its message) and the method returns ``failed`` ({'CANCELLED'}). Any other
    exception is a bug, not bad input: reported as an internal error naming a log file that holds
    its traceback (as the command line does), the method returns ``failed``; never a traceback in
    the user's face. Use it bare (``@reports_errors``) or with arguments."""

    def decorate(method):
        def call(self, *args):
            try:
                return method(self, *args)
            except (UWStereoError, *also) as e:
                self.report({'ERROR'}, f"{prefix}{e}")
                return set(failed)
            except Exception as e:  # noqa: BLE001 (a bug: logged for the report, the operator cancelled)
                self.report({'ERROR'}, f"internal error: {type(e).__name__}: {e} (the traceback is in "
                                       f"{_log_traceback(self)}; please report it)")
                return set(failed)

        # Blender checks the argument count of an operator's methods: the wrapper keeps the method's
        if method.__code__.co_argcount == 2:
            def wrapper(self, context):
                return call(self, context)
        else:
            def wrapper(self, context, other):
                return call(self, context, other)
        return functools.update_wrapper(wrapper, method)

    return decorate if method is None else decorate(method)


def _log_traceback(operator) -> str:
    """The current exception's traceback written to a new log file; returns its path."""
    fd, log = tempfile.mkstemp(prefix=f"uw-stereo-{type(operator).__name__}-", suffix=".log")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(f"{getattr(operator, 'bl_idname', type(operator).__name__)}\n\n{traceback.format_exc()}")
    return log
