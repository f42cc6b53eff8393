"""UW Stereo: refractive underwater stereo photogrammetry for flat-port housings (Blender extension).

This file only registers and unregisters the Blender layer: ``operators`` (settings, operators and
the bpy helpers they need) and ``panels`` (the "UW Stereo" tab of the 3D View sidebar). All the
computation lives in ``uw_stereo_addon`` (the core, which never imports bpy).
"""

from . import operators, panels


def register():
    operators.register()
    panels.register()


def unregister():
    panels.unregister()
    operators.unregister()
