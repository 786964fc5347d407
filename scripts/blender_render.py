"""Renders one frame of a motion.glb from its video camera in Blender, headless (Cycles on the CPU),
to compare with the same frame of overlay.mp4:

    blender -b --factory-startup --python scripts/blender_render.py -- motion.glb FPS FRAME WIDTH HEIGHT OUT.png

A look at an export, not part of mocap; the same Debian-Blender shims as scripts/blender_check.py.
"""

import sys

import bpy
import numpy

if not hasattr(numpy, "bool"):
    numpy.bool = bool


def main():
    glb, fps, frame, width, height, out = sys.argv[sys.argv.index("--") + 1 :][:6]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = int(round(float(fps)))
    bpy.ops.import_scene.gltf(filepath=glb)
    scene.camera = bpy.data.objects["camera"]
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False  # Debian builds Cycles without OpenImageDenoise
    scene.render.resolution_x = int(width)
    scene.render.resolution_y = int(height)
    scene.render.resolution_percentage = 100
    # A grey world light and a sun from above, so the bodies read as shapes.
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs[0].default_value = (0.6, 0.6, 0.6, 1.0)
    scene.world = world
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", type="SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.6, 0.2, 0.4)
    scene.collection.objects.link(sun)
    scene.frame_set(int(frame))
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


main()
