"""Node trees of materials and worlds across the Blender versions we support (4.2+)."""

import bpy


def node_tree(idblock):
    """The node tree of a material or world, switching nodes on where Blender < 5.0 needs it
    (5.0 always uses nodes and deprecates ``use_nodes``)."""
    if bpy.app.version < (5, 0, 0):
        idblock.use_nodes = True
    return idblock.node_tree
