"""Interactive stereo clicking in the Image Editor (the standard practice of stereo-video fish
measurement): click a point in the left image, the editor switches to the right image and draws
the left point's exact epipolar CURVE there (the housings bend the line); click the match near it;
repeat for more points; Enter measures the polyline (uw_stereo.measure_length, so the same checks,
filters and list), Backspace takes the last click back, Esc cancels. The two images come from the
Measure panel's Left / Right Image settings."""

import bpy
import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.measurement.clicks import epipolar_curve
from .errors import reports_errors
from .rig_store import load_stored_rig


def image_to_view(px, size) -> np.ndarray:
    """OpenCV pixels (..., 2) ((0, 0) = centre of the top-left pixel) -> Blender image-editor view
    coordinates (0..1, origin at the bottom-left corner of the image)."""
    w, h = size
    q = np.asarray(px, dtype=float)
    return np.stack([(q[..., 0] + 0.5) / w, 1.0 - (q[..., 1] + 0.5) / h], axis=-1)


def view_to_image(uv, size) -> np.ndarray:
    """The inverse of :func:`image_to_view`."""
    w, h = size
    q = np.asarray(uv, dtype=float)
    return np.stack([q[..., 0] * w - 0.5, (1.0 - q[..., 1]) * h - 0.5], axis=-1)


def _load(path: str):
    """The image datablock of ``path`` (loaded once, pixels not packed into the .blend)."""
    abspath = bpy.path.abspath(path)
    for image in bpy.data.images:
        if bpy.path.abspath(image.filepath) == abspath:
            return image
    return bpy.data.images.load(abspath, check_existing=True)


class UWSTEREO_OT_click_points(bpy.types.Operator):
    """Click points in the left image and their matches on the epipolar curve in the right one, Enter to measure"""

    bl_idname = "uw_stereo.click_points"
    bl_label = "Click Points"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    _handle = None

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return (context.area is not None and context.area.type == 'IMAGE_EDITOR' and bool(s.click_left_image)
                and bool(s.click_right_image) and s.rig_text in bpy.data.texts)

    @reports_errors(also=(RuntimeError,))
    def invoke(self, context, event):
        s = context.scene.uw_stereo
        self.rig = load_stored_rig(context.scene)
        self.images = [_load(s.click_left_image), _load(s.click_right_image)]
        for image in self.images:
            if tuple(image.size) != tuple(self.rig.left.image_size):
                self.report({'ERROR'}, f"{image.name} is {image.size[0]}x{image.size[1]} px, the calibration is for "
                                       f"{self.rig.left.image_size[0]}x{self.rig.left.image_size[1]} px")
                return {'CANCELLED'}
        self.left, self.right, self.curve = [], [], None
        self._show(context, 0)
        UWSTEREO_OT_click_points._handle = bpy.types.SpaceImageEditor.draw_handler_add(
            self._draw, (context,), 'WINDOW', 'POST_PIXEL')
        context.window_manager.modal_handler_add(self)
        self._status(context)
        return {'RUNNING_MODAL'}

    def _show(self, context, k):
        context.space_data.image = self.images[k]

    def _status(self, context):
        side = "LEFT" if len(self.left) == len(self.right) else "RIGHT (on the curve)"
        context.area.header_text_set(f"UW Stereo: click point {len(self.right) + 1} in the {side} image; "
                                     f"Enter measures {len(self.right)} point(s), Backspace undoes, Esc cancels")

    def modal(self, context, event):
        context.area.tag_redraw()
        if event.type == 'ESC' and event.value == 'PRESS':
            self._end(context)
            return {'CANCELLED'}
        if event.type == 'BACK_SPACE' and event.value == 'PRESS':
            if len(self.left) > len(self.right):
                self.left.pop()
                self.curve = None
                self._show(context, 0)
            elif self.right:
                self.right.pop()
                self._set_curve()
                self._show(context, 1)
            self._status(context)
            return {'RUNNING_MODAL'}
        if event.type in ('RET', 'NUMPAD_ENTER') and event.value == 'PRESS':
            return self._measure(context)
        if event.type == 'LEFTMOUSE' and event.value == 'PRESS':
            region = context.region
            if not (0 <= event.mouse_region_x < region.width and 0 <= event.mouse_region_y < region.height):
                return {'PASS_THROUGH'}  # a click on the header, the sidebar or another editor
            uv = region.view2d.region_to_view(event.mouse_region_x, event.mouse_region_y)
            px = view_to_image(uv, self.rig.left.image_size)
            if not self.rig.left.pinhole.in_image(px):
                self.report({'WARNING'}, "click inside the image")
                return {'RUNNING_MODAL'}
            if len(self.left) == len(self.right):
                self.left.append(px)
                try:
                    self._set_curve()
                except UWStereoError as e:
                    self.left.pop()
                    self.report({'WARNING'}, str(e))
                    return {'RUNNING_MODAL'}
                self._show(context, 1)
            else:
                self.right.append(px)
                self.curve = None
                self._show(context, 0)
            self._status(context)
            return {'RUNNING_MODAL'}
        return {'PASS_THROUGH'}

    def _set_curve(self):
        s = bpy.context.scene.uw_stereo
        self.curve = epipolar_curve(self.rig, self.left[-1], (max(s.correct_near, 0.1), max(s.correct_far, 1.0)))

    def _measure(self, context):
        self._end(context)
        n = len(self.right)
        if n < 2:
            self.report({'ERROR'}, f"{n} point(s) clicked in both images; a length needs 2 or more")
            return {'CANCELLED'}
        s = context.scene.uw_stereo
        points = "; ".join(f"{a[0]:.3f} {a[1]:.3f} {b[0]:.3f} {b[1]:.3f}" for a, b in zip(self.left, self.right))
        try:
            bpy.ops.uw_stereo.measure_length(left_image=s.click_left_image, right_image=s.click_right_image,
                                             points=points, refine=s.click_refine)
        except RuntimeError as e:  # the measurement's own error report, already shown
            self.report({'ERROR'}, str(e).strip())
            return {'CANCELLED'}
        return {'FINISHED'}

    def _end(self, context):
        if UWSTEREO_OT_click_points._handle is not None:
            bpy.types.SpaceImageEditor.draw_handler_remove(UWSTEREO_OT_click_points._handle, 'WINDOW')
            UWSTEREO_OT_click_points._handle = None
        context.area.header_text_set(None)

    def _draw(self, context):
        """The epipolar curve (on the right image) and the clicked points, in region pixels."""
        region = context.region
        size = self.rig.left.image_size
        shader = gpu.shader.from_builtin('UNIFORM_COLOR')

        def to_region(px):
            return [region.view2d.view_to_region(*uv, clip=False) for uv in image_to_view(px, size)]

        showing_right = context.space_data.image == self.images[1]
        if showing_right and self.curve is not None:
            good = np.all(np.isfinite(self.curve), axis=1)
            if good.sum() >= 2:
                batch = batch_for_shader(shader, 'LINE_STRIP', {"pos": to_region(self.curve[good])})
                shader.uniform_float("color", (0.1, 1.0, 0.3, 1.0))
                batch.draw(shader)
        points = self.right if showing_right else self.left
        if points:
            batch = batch_for_shader(shader, 'POINTS', {"pos": to_region(np.array(points))})
            shader.uniform_float("color", (1.0, 0.8, 0.1, 1.0))
            gpu.state.point_size_set(6.0)
            batch.draw(shader)


classes = (UWSTEREO_OT_click_points,)
