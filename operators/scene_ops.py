"""Operators of the virtual rig and the synthetic scenes: build the rig, read it back, add a
target, generate poses, render a stereo set (modal with progress and Esc; synchronous headless)."""

import json

import bpy
import numpy as np

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.geometry.poses import Pose
from ..uw_stereo_addon.imaging.synthetic import sample_poses
from ..uw_stereo_addon.imaging.targets import parse_target
from . import render, rig_builder, scene_builder, water
from .cli_job import redo_note
from .errors import reports_errors
from .names import POSES_TEXT, RIG_ROOT, TARGET, WATER
from .rig_reader import read_rig
from .rig_store import load_stored_rig, store_rig, stored_rig_text
from .texts import write_text


def stored_poses() -> tuple[str, list[Pose]]:
    """(target spec, poses) of the scene's pose list; raises UWStereoError if there is none."""
    text = bpy.data.texts.get(POSES_TEXT)
    if text is None:
        raise UWStereoError("no poses in this file: generate poses first")
    try:
        data = json.loads(text.as_string())
        return data["target"], [Pose(np.array(p["R"], dtype=float), np.array(p["t_m"], dtype=float))
                                for p in data["poses"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        raise UWStereoError(f"text '{POSES_TEXT}' is damaged: generate poses again") from None


class UWSTEREO_OT_build_rig(bpy.types.Operator):
    """Build the virtual housing rig (cameras, glass ports, water) of the scene's stereo rig"""

    bl_idname = "uw_stereo.build_rig"
    bl_label = "Build Virtual Rig"
    bl_options = {'REGISTER', 'UNDO'}

    replace_existing: bpy.props.BoolProperty(name="Replace Existing", default=False,
                                             description="Replace a virtual rig already in the file")

    @classmethod
    def poll(cls, context):
        return stored_rig_text(context.scene) is not None

    @reports_errors
    def execute(self, context):
        rig = load_stored_rig(context.scene)
        rig_builder.build_rig(context.scene, rig, replace=self.replace_existing)
        if rig.left.pinhole.has_distortion or rig.right.pinhole.has_distortion:
            self.report({'INFO'}, "Built the virtual rig; Blender cannot show lens distortion in the viewport, "
                                  "renders apply it exactly after rendering")
        else:
            self.report({'INFO'}, "Built the virtual rig")
        return {'FINISHED'}


class UWSTEREO_OT_rig_from_scene(bpy.types.Operator):
    """Read the stereo rig back from the virtual rig in the scene (after moving cameras or ports)"""

    bl_idname = "uw_stereo.rig_from_scene"
    bl_label = "Rig From Scene"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return RIG_ROOT in bpy.data.objects

    @reports_errors
    def execute(self, context):
        rig, diffs = read_rig(bpy.data.objects[RIG_ROOT])
        store_rig(context.scene, rig)
        if diffs:
            self.report({'WARNING'}, f"Rig read from the scene, {len(diffs)} value(s) changed: " + "; ".join(diffs[:3]))
        else:
            self.report({'INFO'}, "The scene matches the stored rig exactly")
        return {'FINISHED'}


class UWSTEREO_OT_set_water(bpy.types.Operator):
    """Apply the water medium settings (absorption, scattering, marine snow) to the virtual rig"""

    bl_idname = "uw_stereo.set_water"
    bl_label = "Apply Water"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return WATER in bpy.data.objects

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        water.set_water_medium(context.scene, enabled=s.water_medium, absorption_per_m=tuple(s.absorption_per_m),
                               scattering_per_m=s.scattering_per_m, anisotropy=s.anisotropy,
                               particles=s.particles, seed=s.seed)
        self.report({'INFO'}, "Water medium " + ("on" if s.water_medium else "off"))
        return {'FINISHED'}


class UWSTEREO_OT_add_target(bpy.types.Operator):
    """Add the target of the Target spec (chessboard, ChArUco, circles, scale bar, specimens, surface)"""

    bl_idname = "uw_stereo.add_target"
    bl_label = "Add Target"
    bl_options = {'REGISTER', 'UNDO'}

    replace_existing: bpy.props.BoolProperty(name="Replace Existing", default=False)

    @reports_errors
    def execute(self, context):
        settings = context.scene.uw_stereo
        target = parse_target(settings.target_spec)
        scene_builder.build_target(context.scene, target, emissive=settings.emissive_target,
                                   replace=self.replace_existing)
        self.report({'INFO'}, f"Added {target.spec}")
        return {'FINISHED'}


class UWSTEREO_OT_generate_poses(bpy.types.Operator):
    """Generate target poses seen by both cameras over the image, and show the first"""

    bl_idname = "uw_stereo.generate_poses"
    bl_label = "Generate Poses"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return RIG_ROOT in bpy.data.objects and TARGET in bpy.data.objects

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        rig, _ = read_rig(bpy.data.objects[RIG_ROOT])
        target = parse_target(bpy.data.objects[TARGET]["uw_target"])
        poses = sample_poses(rig, target.outline, s.pose_count, depth_range_m=(s.depth_near, s.depth_far),
                             max_tilt_deg=s.max_tilt_deg, seed=s.seed)
        write_text(POSES_TEXT, json.dumps({"target": target.spec, "seed": s.seed, "poses": [p.to_dict() for p in poses]},
                                          indent=1) + "\n")
        scene_builder.place_target(bpy.data.objects[TARGET], poses[0])
        self.report({'INFO'}, f"{len(poses)} poses at {s.depth_near:g}-{s.depth_far:g} m")
        return {'FINISHED'}


class UWSTEREO_OT_render_set(bpy.types.Operator):
    """Render left/right images of every pose with Cycles, with ground_truth.json (Esc cancels). Undo restores the scene (render settings, target pose); the images written stay on disk"""

    bl_idname = "uw_stereo.render_set"
    bl_label = "Render Stereo Set"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False,
                                      description="Replace images already in the output folder")

    _timer = None
    _jobs = None
    running = False  # one render at a time (class-wide)

    @classmethod
    def poll(cls, context):
        return (not cls.running and RIG_ROOT in bpy.data.objects
                and TARGET in bpy.data.objects and POSES_TEXT in bpy.data.texts)

    def draw(self, context):
        """The Adjust Last Operation panel: no settings (a change would undo and render everything again)."""
        redo_note(self.layout)

    def _start(self, context):
        scene = context.scene
        s = scene.uw_stereo
        rig, diffs = read_rig(bpy.data.objects[RIG_ROOT])
        spec, poses = stored_poses()
        target_obj = bpy.data.objects[TARGET]
        if target_obj["uw_target"] != spec:
            raise UWStereoError(f"the poses were generated for {spec}, the scene's target is "
                                f"{target_obj['uw_target']}: generate poses again")
        device = render.configure_cycles(scene, samples=s.samples, seed=s.seed, device=s.device)
        info = {"engine": "CYCLES", "device": device, "samples": s.samples, "seed": s.seed,
                "blender": bpy.app.version_string, "rig_changed_in_scene": diffs}
        return render.iter_render_set(scene, rig, target_obj, parse_target(spec), poses,
                                      bpy.path.abspath(s.output_dir), overwrite=self.overwrite, render_info=info)

    @reports_errors
    def execute(self, context):
        self._jobs = self._start(context)
        if bpy.app.background:
            for done, total, name in self._jobs:
                print(f"uw_stereo.render_set: {done}/{total} {name}", flush=True)
            self.report({'INFO'}, f"Rendered the stereo set into {context.scene.uw_stereo.output_dir}")
            return {'FINISHED'}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 1)
        UWSTEREO_OT_render_set.running = True
        return {'RUNNING_MODAL'}

    @reports_errors
    def modal(self, context, event):
        if event.type == 'ESC':
            self._jobs.close()
            self._finish(context)
            self.report({'WARNING'}, "Rendering cancelled; the images already written are complete")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            done, total, name = next(self._jobs)
        except StopIteration:
            self._finish(context)
            self.report({'INFO'}, "Rendered the stereo set")
            return {'FINISHED'}
        except Exception:  # leave no timer or progress bar behind, then report the error or show the traceback
            self._finish(context)
            raise
        context.window_manager.progress_update(done / total)
        if context.area:
            context.area.header_text_set(f"UW Stereo: rendered {done}/{total} ({name}), Esc to cancel")
        return {'RUNNING_MODAL'}

    def _finish(self, context):
        UWSTEREO_OT_render_set.running = False
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.area:
            context.area.header_text_set(None)

    def cancel(self, context):
        self._jobs.close()
        self._finish(context)


classes = (UWSTEREO_OT_build_rig, UWSTEREO_OT_rig_from_scene, UWSTEREO_OT_set_water, UWSTEREO_OT_add_target,
           UWSTEREO_OT_generate_poses, UWSTEREO_OT_render_set)
