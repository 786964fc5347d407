"""Imports mocap's exports into Blender and reports where every joint is, for tests/blender.rs.

Run inside Blender (Debian's 3.4.1), headless:

    blender -b --factory-startup --python scripts/blender_check.py -- DIR FPS FRAMES OUT.json

DIR holds motion.glb and person_<id>.bvh; FRAMES is a comma-separated list of video frames (0-based).
OUT.json gets, per file and per person: the animation's frame range (Blender frames: motion.glb's
first sample lands on frame 0, a BVH's on frame 1, the earliest its importer allows), and at each
video frame the world
position of every bone's head (Blender's Z-up world, metres) and the armature's world scale (0 where
motion.glb hides the person). The scene's frame rate is set to FPS, the video's, before each import
(Blender's glTF importer turns seconds into frames at the scene's rate), so frame f is video frame f.
This is a test harness, not part of mocap.
"""

import builtins
import json
import os
import re
import sys

import bpy

# Debian's Blender 3.4.1 runs against Debian's numpy 1.24, which removed the `numpy.bool` alias its
# glTF importer still uses (Blender fixed it upstream in 3.5). Restore the alias before importing.
import numpy

if not hasattr(numpy, "bool"):
    numpy.bool = bool

# The same Blender's BVH importer opens files with mode "rU", which Python 3.11 (Debian's, which
# Blender runs on) no longer accepts; "U" has meant nothing since Python 3.0.
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u


def armature_report(obj, frames, first_frame):
    """`first_frame`: the Blender frame the file's first sample lands on."""
    scene = bpy.context.scene
    action = obj.animation_data.action if obj.animation_data else None
    report = {
        "frame_range": list(action.frame_range) if action else None,
        "frames": {},
    }
    for f in frames:
        scene.frame_set(f + first_frame)
        heads = {pb.name: list(obj.matrix_world @ pb.head) for pb in obj.pose.bones}
        report["frames"][str(f)] = {"heads": heads, "scale": list(obj.matrix_world.to_scale())}
    return report


def clear(fps):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.scene.render.fps = fps
    bpy.context.scene.render.fps_base = 1.0


def main():
    directory, fps, frames, out = sys.argv[sys.argv.index("--") + 1 :][:4]
    fps = int(round(float(fps)))
    frames = [int(f) for f in frames.split(",")]
    report = {"glb": {}, "bvh": {}}

    clear(fps)
    scene = bpy.context.scene
    bpy.ops.import_scene.gltf(filepath=os.path.join(directory, "motion.glb"))
    report["glb_objects"] = sorted(o.name for o in bpy.data.objects)
    for obj in bpy.data.objects:
        if obj.type == "ARMATURE":
            report["glb"][obj.name] = armature_report(obj, frames, 0)
    camera = bpy.data.objects.get("camera")
    if camera is not None:
        report["camera"] = {"location": list(camera.matrix_world.translation)}

    for name in sorted(os.listdir(directory)):
        match = re.fullmatch(r"(person_\d+)\.bvh", name)
        if not match:
            continue
        clear(fps)
        # Blender's BVH importer starts at frame 1 at the earliest.
        bpy.ops.import_anim.bvh(
            filepath=os.path.join(directory, name), frame_start=1, update_scene_fps=False
        )
        armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
        report["bvh"][match.group(1)] = armature_report(armatures[0], frames, 1)

    with open(out, "w") as f:
        json.dump(report, f)


main()
