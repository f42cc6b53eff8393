"""Errors in the bpy layer: its own error class, and the one way an operator reports an error
(:func:`reports_errors`: the core's UWStereoError becomes the operator's error report)."""

import functools

from ..uw_stereo_addon import UWStereoError


class RigBuildError(UWStereoError):
    """The rig cannot be represented in Blender, or the scene already holds one."""


def reports_errors(method=None, *, also: tuple = (), prefix: str = "", failed=frozenset({'CANCELLED'})):
    """Decorator of an operator's method (``execute``, ``invoke``, ``modal``, ``done``...): a
    UWStereoError, or an exception of a type in ``also``, raised in it is reported as an error
    (``prefix`` + its message) and the method returns ``failed`` ({'CANCELLED'}). Use it bare
    (``@reports_errors``) or with arguments."""

    def decorate(method):
        def call(self, *args):
            try:
                return method(self, *args)
            except (UWStereoError, *also) as e:
                self.report({'ERROR'}, f"{prefix}{e}")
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
