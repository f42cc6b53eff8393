"""Scene settings of the extension: one PointerProperty, ``scene.uw_stereo``."""

import bpy

from .names import RIG_TEXT


class UWSTEREO_PG_measurement(bpy.types.PropertyGroup):
    """One measurement, kept in the .blend with everything needed to check or redo it."""

    label: bpy.props.StringProperty(name="Label")
    uid: bpy.props.StringProperty(description="Identifier shared with the measurement's 3-D polyline object")
    kind: bpy.props.EnumProperty(name="Kind", items=[('LENGTH', "Length", "Polyline length between clicked points"),
                                                     ('HEIGHT', "Height", "Height of a point above a base plane"),
                                                     ('PLANE', "Plane", "Plane fitted to model points (value: RMS)"),
                                                     ('COUNT', "Count", "Individuals counted at one clicked point")])
    source: bpy.props.StringProperty(name="Source", description="The images, or the mesh object measured on")
    left_image: bpy.props.StringProperty(name="Left Image", subtype='FILE_PATH')
    right_image: bpy.props.StringProperty(name="Right Image", subtype='FILE_PATH')
    pixels_json: bpy.props.StringProperty(description="[[xl, yl, xr, yr], ...] ORIGINAL pixels")
    points_json: bpy.props.StringProperty(description="[[X, Y, Z], ...] m, left camera frame")
    value_mm: bpy.props.FloatProperty(name="Value (mm)")
    sigma_mm: bpy.props.FloatProperty(name="Sigma (mm)")
    sigma_pixels_mm: bpy.props.FloatProperty()
    sigma_calibration_mm: bpy.props.FloatProperty(description="-1: the rig carries no calibration covariance")
    range_m: bpy.props.FloatProperty(name="Range (m)")
    gap_mm: bpy.props.FloatProperty(name="Ray Gap (mm)")
    reprojection_px: bpy.props.FloatProperty()
    rig_digest: bpy.props.StringProperty(description="SHA-1 of the rig the measurement was made with")
    # ---- where and when, and the user's own fields (the field dataset: docs/measurements.md)
    set_name: bpy.props.StringProperty(name="Set", description="The stereo set (deployment, transect) it was made in")
    pair: bpy.props.StringProperty(name="Pair", description="The image pair's name in its set")
    frame: bpy.props.IntProperty(name="Frame", default=-1, min=-1,
                                 description="Video frame of the pair (-1: not a video frame)")
    time_s: bpy.props.FloatProperty(name="Time (s)", default=-1.0, description="Time into the video (-1: not known)")
    species: bpy.props.StringProperty(name="Species", description="Species or class (e.g. 'Pagrus auratus')")
    number: bpy.props.IntProperty(name="Number", default=1, min=0, description="Individuals the measurement stands for")
    comment: bpy.props.StringProperty(name="Comment")
    warnings: bpy.props.StringProperty(description="What the refinement warned of when it was made")


def _show_survey_pair(settings, context):
    """Choosing a loaded survey pair shows its surface alone."""
    from .survey_ops import show_survey_pair

    show_survey_pair(settings, context)


def _show_active_pair(settings, context):
    """Choosing a pair shows its dense surface, where it has one, and hides the others'."""
    from .reconstruct_ops import show_active_pair

    show_active_pair(settings, context)


class UWSTEREO_PG_pair(bpy.types.PropertyGroup):
    """One imported stereo pair: its key and the two image files (image datablocks of the same paths)."""

    name: bpy.props.StringProperty(name="Pair")
    left: bpy.props.StringProperty(name="Left", subtype='FILE_PATH')
    right: bpy.props.StringProperty(name="Right", subtype='FILE_PATH')


class UWSTEREO_PG_settings(bpy.types.PropertyGroup):
    """Per-scene settings of UW Stereo (stored in the .blend)."""

    defaults_applied: bpy.props.BoolProperty(
        description="The extension's preference defaults were copied into these settings (new files only)")
    rig_text: bpy.props.StringProperty(
        name="Rig Text",
        description="Text datablock holding the scene's stereo rig as JSON (survives save and reload)",
        default=RIG_TEXT,
    )
    table_distances: bpy.props.StringProperty(
        name="Distances (m)",
        description="Object distances in metres, separated by spaces, for the refraction report",
        default="0.5 1 1.5 2 3 5",
    )
    reference_distance: bpy.props.FloatProperty(
        name="Reference (m)",
        description="Distance at which the refraction-absorbing pinhole of the report is fitted",
        default=1.5, min=0.05, soft_max=20.0, unit='LENGTH',
    )
    # ---- synthetic scene and rendering
    target_spec: bpy.props.StringProperty(
        name="Target", description="Target spec, e.g. chessboard:9x6:40 (inner corners cols x rows, square mm)",
        default="chessboard:9x6:40")
    emissive_target: bpy.props.BoolProperty(
        name="Emissive", description="Self-lit target (exact geometry, no lights); off: diffuse target and a sun",
        default=True)
    pose_count: bpy.props.IntProperty(name="Poses", description="Number of target poses", default=12, min=1, max=500)
    depth_near: bpy.props.FloatProperty(name="Near (m)", default=1.0, min=0.05, unit='LENGTH')
    depth_far: bpy.props.FloatProperty(name="Far (m)", default=2.5, min=0.05, unit='LENGTH')
    max_tilt_deg: bpy.props.FloatProperty(name="Max Tilt (deg)", default=40.0, min=0.0, max=75.0)
    seed: bpy.props.IntProperty(name="Seed", description="Seed of the poses and of Cycles", default=0, min=0)
    samples: bpy.props.IntProperty(name="Samples", default=16, min=1, max=4096)
    device: bpy.props.EnumProperty(
        name="Device", items=[('CPU', "CPU", "Render on the CPU"), ('GPU', "GPU", "Render on the GPU"),
                              ('AUTO', "Auto", "GPU when Cycles sees one, else CPU")], default='CPU')
    water_medium: bpy.props.BoolProperty(
        name="Water Medium", description="Absorption and scattering in the water (realistic images; off for "
        "geometry tests)", default=False)
    absorption_per_m: bpy.props.FloatVectorProperty(
        name="Absorption (1/m)", description="Absorption coefficients of the water, red green blue, per metre",
        size=3, default=(0.45, 0.07, 0.04), min=0.0, soft_max=5.0)
    scattering_per_m: bpy.props.FloatProperty(name="Scattering (1/m)", default=0.1, min=0.0, soft_max=5.0)
    anisotropy: bpy.props.FloatProperty(name="Anisotropy", description="Forward scattering of the particles",
                                        default=0.9, min=-0.99, max=0.99)
    particles: bpy.props.IntProperty(name="Marine Snow", description="Number of floating specks",
                                     default=0, min=0, max=200000)
    output_dir: bpy.props.StringProperty(name="Output", description="Stereo-set folder to write (left/, right/)",
                                         subtype='DIR_PATH', default="//stereo_set")
    # ---- import
    import_mode: bpy.props.EnumProperty(
        name="Pairing", default='FOLDERS',
        items=[('FOLDERS', "left/ and right/", "One folder holding left/ and right/ with the same file names"),
               ('PATTERN', "Name Patterns", "One folder; left and right told apart by name patterns"),
               ('INDEX', "By Index", "Two folders; the k-th image of each (natural name order)"),
               ('TIME', "By EXIF Time", "Two folders of JPEGs; by capture time (clock offset found)"),
               ('VIDEO', "Two Videos", "Frame pairs of two videos (frame offset given or found from a flash)")])
    import_folder: bpy.props.StringProperty(name="Folder", subtype='DIR_PATH')
    import_pattern: bpy.props.StringProperty(name="Patterns", default="left*,right*",
                                             description="Left and right name globs, comma separated")
    import_left: bpy.props.StringProperty(name="Left", subtype='FILE_PATH', description="Left folder or video")
    import_right: bpy.props.StringProperty(name="Right", subtype='FILE_PATH', description="Right folder or video")
    import_tolerance_s: bpy.props.FloatProperty(name="Tolerance (s)", default=0.2, min=0.0,
                                                description="Largest capture-time difference of a pair")
    video_offset: bpy.props.IntProperty(name="Frame Offset", default=0,
                                        description="Right frame number minus left frame number of the same moment")
    video_find_offset: bpy.props.BoolProperty(name="Find Offset From a Flash", default=False)
    video_step: bpy.props.IntProperty(name="Every Nth Frame", default=25, min=1)
    video_out: bpy.props.StringProperty(name="Frames Folder", subtype='DIR_PATH', default="//frames",
                                        options={'PATH_SUPPORTS_BLEND_RELATIVE'},
                                        description="Where the frame pairs are written (left/, right/)")
    import_pack: bpy.props.BoolProperty(name="Pack Pixels", default=False,
                                        description="Store the images' pixels in the .blend (large files)")
    pairs: bpy.props.CollectionProperty(type=UWSTEREO_PG_pair)
    active_pair: bpy.props.IntProperty(default=0, min=0, update=_show_active_pair)
    import_report: bpy.props.StringProperty(description="What the last import paired and left out")
    # ---- calibration
    air_set: bpy.props.StringProperty(name="In Air", subtype='DIR_PATH',
                                      description="In-air stereo set (a folder with left/ and right/)")
    water_set: bpy.props.StringProperty(name="Underwater", subtype='DIR_PATH',
                                        description="Underwater stereo set (a folder with left/ and right/)")
    glass_thickness_mm: bpy.props.FloatVectorProperty(name="Glass (mm)", size=2, default=(8.0, 8.0), min=0.0,
                                                      description="Port glass thickness, left and right, mm")
    n_glass: bpy.props.FloatVectorProperty(name="Glass Index", size=2, default=(1.49, 1.49), min=1.0, max=2.5,
                                           description="Refractive index of each port (acrylic 1.49, glass 1.52)")
    n_water: bpy.props.FloatProperty(name="Water Index", default=1.341, min=1.0, max=1.5, precision=4,
                                     description="Refractive index of the water (sea water ~1.341 at 550 nm)")
    estimate_water: bpy.props.BoolProperty(name="Estimate Water Index", default=False)
    port_type: bpy.props.EnumProperty(
        name="Ports", default='FLAT',
        items=(('FLAT', "Flat Ports", "A flat port on each housing"),
               ('DOME', "Dome Ports", "A dome port on each housing: its decentring is estimated"),
               ('SHARED', "Shared Interface", "Cameras in air behind one flat wall (a tank): the left glass values "
                                              "describe it")),
        description="What the cameras look through")
    dome_radius_mm: bpy.props.FloatVectorProperty(name="Dome Radius (mm)", size=2, default=(50.0, 50.0), min=1.0,
                                                  description="Inner radius of each dome port, left and right, mm")
    air_housings: bpy.props.BoolProperty(
        name="In-Air Images with Housings", default=False,
        description="The in-air calibration images were taken with the cameras in their housings (the housings "
                    "are then modelled in air); off: taken without housings")
    calibration_dir: bpy.props.StringProperty(name="Output", subtype='DIR_PATH', default="//calibration",
                                              options={'PATH_SUPPORTS_BLEND_RELATIVE'},
                                              description="Folder for rig.json and the report")
    # ---- correction and rectification
    correct_set: bpy.props.StringProperty(name="Images", subtype='DIR_PATH',
                                          description="Underwater stereo set to correct (left/, right/); empty: "
                                                      "the calibration's underwater set")
    correct_pair: bpy.props.StringProperty(name="Only Pair",
                                           description="File name of one pair to correct (empty: the whole set)")
    correct_near: bpy.props.FloatProperty(name="Near (m)", default=0.5, min=0.05, unit='LENGTH',
                                          description="Nearest working distance the correction is balanced for")
    correct_far: bpy.props.FloatProperty(name="Far (m)", default=4.0, min=0.05, unit='LENGTH',
                                         description="Farthest working distance the correction is balanced for")
    correct_centre: bpy.props.EnumProperty(
        name="Virtual Centre", default='best-fit',
        items=[('best-fit', "Best Fit", "Virtual pinhole at the point closest to the rays in water (smallest residuals)"),
               ('camera', "Camera", "Virtual pinhole at the camera centre (the reference-distance correction of [1], docs/references.md)")])
    correct_alpha: bpy.props.FloatProperty(name="Keep Borders", default=0.0, min=0.0, max=1.0,
                                           description="0: only valid pixels in the rectified images; 1: every "
                                                       "original pixel kept (black borders)")
    corrected_dir: bpy.props.StringProperty(name="Output", subtype='DIR_PATH', default="//rectified",
                                            options={'PATH_SUPPORTS_BLEND_RELATIVE'},
                                            description="Folder for the rectified images (never an input folder)")
    # ---- measurement
    # ---- dense reconstruction
    reconstruct_near: bpy.props.FloatProperty(name="Near (m)", default=0.5, min=0.05, unit='LENGTH',
                                              description="Nearest distance of the scene (sets the disparity search)")
    reconstruct_far: bpy.props.FloatProperty(name="Far (m)", default=3.0, min=0.05, unit='LENGTH',
                                             description="Farthest distance of the scene (narrower: faster, fewer "
                                                         "wrong matches)")
    reconstruct_step: bpy.props.IntProperty(name="Point Step (px)", default=2, min=1, max=32,
                                            description="A surface point every so many rectified pixels")
    reconstruct_dir: bpy.props.StringProperty(name="Output", subtype='DIR_PATH', default="//reconstruction",
                                              options={'PATH_SUPPORTS_BLEND_RELATIVE'},
                                              description="Folder for the surfaces (PLY, metres, left camera frame)")
    reconstruct_overwrite: bpy.props.BoolProperty(name="Replace Existing", default=False,
                                                  description="Make a surface or model again over the earlier one")
    measurements: bpy.props.CollectionProperty(type=UWSTEREO_PG_measurement)
    active_measurement: bpy.props.IntProperty(default=0, min=0)
    pixel_sigma: bpy.props.FloatProperty(name="Click Sigma (px)", default=0.3, min=0.01, max=10.0,
                                         description="Pixel noise of a click (0.3 for careful clicks on sharp points)")
    max_gap_mm: bpy.props.FloatProperty(name="Max Ray Gap (mm)", default=5.0, min=0.0,
                                        description="Quality rule: a measurement with a point whose two rays pass "
                                                    "farther apart fails (0: off)")
    max_sigma_pct: bpy.props.FloatProperty(name="Max Sigma (%)", default=2.0, min=0.0,
                                           description="Quality rule: a length whose sigma is a larger share of it "
                                                       "fails (0: off)")
    max_range_m: bpy.props.FloatProperty(name="Max Range (m)", default=5.0, min=0.0, unit='LENGTH',
                                         description="Quality rule: a measurement farther from the left camera fails "
                                                     "(0: off)")
    max_obliquity_deg: bpy.props.FloatProperty(name="Max Obliquity (deg)", default=60.0, min=0.0, max=90.0,
                                               description="Quality rule: a measurement turned farther from facing "
                                                           "the cameras fails (0: off)")
    max_reprojection_px: bpy.props.FloatProperty(name="Max Reprojection (px)", default=1.0, min=0.0,
                                                 description="Quality rule: a point reprojecting farther from its "
                                                             "pixels fails (0: off)")
    click_left_image: bpy.props.StringProperty(name="Left Image", subtype='FILE_PATH',
                                               description="Left image of the pair to click in (Image Editor)")
    click_right_image: bpy.props.StringProperty(name="Right Image", subtype='FILE_PATH',
                                                description="Right image of the pair to click in")
    click_refine: bpy.props.BoolProperty(name="Refine Right Clicks", default=True,
                                         description="Template matching along the epipolar curve")
    base_plane: bpy.props.FloatVectorProperty(name="Base Plane", size=4, default=(0.0, 0.0, 0.0, 0.0),
                                              description="n_x, n_y, n_z, d (object frame, m) of the last fitted plane")
    base_plane_object: bpy.props.StringProperty(description="The object the base plane was fitted on")
    max_curve_px: bpy.props.FloatProperty(name="Epipolar Warning (px)", default=3.0, min=0.0,
                                          description="Warn when a right click is farther from the epipolar curve")
    # ---- surveys (survey_ops): every pair of a survey folder on Dask
    survey_folder: bpy.props.StringProperty(name="Survey", subtype='DIR_PATH',
                                            description="Survey folder: survey.json, the calibration, the stereo sets")
    survey_out: bpy.props.StringProperty(name="Output", subtype='DIR_PATH', default="//survey",
                                         options={'PATH_SUPPORTS_BLEND_RELATIVE'},
                                         description="Folder for the pairs' surfaces and the tables (a rerun goes "
                                                     "on where it stopped)")
    survey_workers: bpy.props.IntProperty(name="Workers", default=0, min=0, max=256,
                                          description="Worker processes of the local cluster (0: one per core)")
    survey_preview_points: bpy.props.IntProperty(name="Preview Vertices", default=20000, min=100, max=10_000_000,
                                                 description="Each loaded pair's surface decimated to at most this "
                                                             "many vertices (Full Resolution loads one whole)")
    survey_pairs: bpy.props.CollectionProperty(type=UWSTEREO_PG_pair)  # name: its object; left: its PLY file
    survey_active: bpy.props.IntProperty(default=0, min=0, update=_show_survey_pair)
    survey_scheduler: bpy.props.StringProperty(name="Scheduler",
                                               description="A running Dask scheduler's address, e.g. "
                                                           "tcp://10.0.0.5:8786 (empty: a local cluster)")
    # ---- planning: the predicted precision over a grid of the rig frame (x right, y down, z forward)
    plan_x_m: bpy.props.FloatVectorProperty(name="X (m)", size=2, default=(-2.0, 2.0), unit='LENGTH',
                                            description="Low and high x of the grid (rig frame: right), metres")
    plan_y_m: bpy.props.FloatVectorProperty(name="Y (m)", size=2, default=(-1.5, 1.5), unit='LENGTH',
                                            description="Low and high y of the grid (rig frame: down), metres")
    plan_z_m: bpy.props.FloatVectorProperty(name="Z (m)", size=2, default=(0.2, 4.0), unit='LENGTH',
                                            description="Low and high z of the grid (rig frame: forward), metres")
    plan_points: bpy.props.IntVectorProperty(name="Points", size=3, default=(24, 24, 24), min=2, max=128,
                                             description="Grid points along x, y and z")
    plan_pixel_sigma: bpy.props.FloatProperty(name="Pixel Sigma (px)", default=0.3, min=0.01, max=10.0,
                                              description="1-sigma of a clicked or matched point in each image "
                                                          "coordinate")
    plan_length_mm: bpy.props.FloatProperty(name="Length (mm)", default=500.0, min=1.0, soft_max=5000.0,
                                            description="The length whose precision is predicted (e.g. a scale "
                                                        "bar, a fish)")
    plan_quantity: bpy.props.EnumProperty(
        name="Show", default='length_worst',
        description="What the slices show (pixels + calibration where the rig carries its calibration's "
                    "covariance, pixels only otherwise)",
        items=[('length_worst', "Length Sigma, Worst", "Sigma of the length in its worst orientation"),
               ('length_mean', "Length Sigma, Mean", "Sigma of the length, mean over its orientations"),
               ('depth', "Depth Sigma", "Point sigma along the line of sight from the rig's centre"),
               ('lateral', "Lateral Sigma", "Point sigma across the line of sight (RMS of the two directions)")])
    plan_ranges: bpy.props.StringProperty(name="Range Slices (m)", default="",
                                          description="Ranges (rig z, metres) of extra slices across the view, "
                                                      "separated by spaces; empty: none")
    plan_summary: bpy.props.StringProperty(description="One line on the last prediction (overlap, value range)")


classes = (UWSTEREO_PG_measurement, UWSTEREO_PG_pair, UWSTEREO_PG_settings)


def register_scene_settings():
    bpy.types.Scene.uw_stereo = bpy.props.PointerProperty(type=UWSTEREO_PG_settings)


def unregister_scene_settings():
    del bpy.types.Scene.uw_stereo
