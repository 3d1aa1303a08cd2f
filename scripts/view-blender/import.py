# Driver of scripts/view-blender.sh, run by Blender in the background:
#   blender -b --factory-startup -noaudio --python import.py -- OUT_DIR [--times T,...] FILE...
# Imports each .obj, .ply or .glb with Blender's own importer (axes as the importer's defaults),
# prints what arrived (meshes, vertices, uv layers, materials and their images, animations,
# which meshes a flipbook shows at each time), and renders it with Cycles to OUT_DIR/<name>.png
# (a .glb with animation to OUT_DIR/<name>_<frame>.png), framed from Blender's front (−Y), +Z up.
import math
import os
import sys

import bpy
import numpy
from mathutils import Vector

# Debian 12's Blender 3.4 glTF importer calls numpy.bool, which numpy 1.24 removed.
if "bool" not in numpy.__dict__:
    numpy.bool = bool

args = sys.argv[sys.argv.index("--") + 1:]
out_dir = args.pop(0)
times = [0.0]
if args and args[0] == "--times":
    args.pop(0)
    times = [float(t) for t in args.pop(0).split(",")]


def load(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        bpy.ops.import_scene.obj(filepath=path)
    elif ext == ".ply":
        bpy.ops.import_mesh.ply(filepath=path)
        attach_ply_texture(path)
    else:
        bpy.ops.import_scene.gltf(filepath=path)


def attach_ply_texture(path):
    """Blender's PLY importer reads uvs but not the TextureFile comment: a material by hand."""
    with open(path, "rb") as f:
        header = f.read(4096).split(b"end_header")[0].decode("latin-1")
    names = [l.split()[2] for l in header.splitlines() if l.startswith("comment TextureFile ")]
    if not names:
        return
    clamp = "comment TextureWrap clamp" in header.splitlines()
    mat = bpy.data.materials.new("TextureFile")
    mat.use_nodes = True
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.load(os.path.join(os.path.dirname(path), names[0]))
    tex.extension = "EXTEND" if clamp else "REPEAT"  # blobtex's TextureWrap comment
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    for o in bpy.context.selected_objects:
        o.data.materials.append(mat)


def report(path):
    print("FILE", path)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    for k, o in enumerate(meshes):
        if len(meshes) > 4 and 1 < k < len(meshes) - 1:
            if k == 2:
                print("  ... %d more meshes" % (len(meshes) - 3))
            continue
        m = o.data
        images = []
        for mat in m.materials:
            if mat and mat.use_nodes:
                images += ["%s %dx%d" % (n.image.filepath or "(embedded)", *n.image.size)
                           for n in mat.node_tree.nodes if n.type == "TEX_IMAGE" and n.image]
        print("  mesh %s: %d vertices, %d faces, uv layers %s, materials %s, images %s" % (
            o.name, len(m.vertices), len(m.polygons), [u.name for u in m.uv_layers],
            [mt.name for mt in m.materials if mt], images))
    if bpy.data.actions:
        print("  animations: %d actions" % len(bpy.data.actions))


def shown_meshes():
    return [o for o in bpy.data.objects if o.type == "MESH" and o.matrix_world.to_scale().length > 1e-9]


def frame_view(scene, objects):
    lo = Vector((math.inf,) * 3)
    hi = -lo
    for o in objects:
        for c in o.bound_box:
            w = o.matrix_world @ Vector(c)
            lo = Vector(map(min, lo, w))
            hi = Vector(map(max, hi, w))
    centre, radius = (lo + hi) / 2, max((hi - lo).length / 2, 1e-6)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.data.angle = math.radians(40)
    cam.location = centre + Vector((0, -radius / math.tan(cam.data.angle / 2) * 1.1, 0))
    cam.rotation_euler = (math.radians(90), 0, 0)
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    scene.collection.objects.link(sun)
    sun.rotation_euler = (math.radians(50), math.radians(-30), 0)
    sun.data.energy = 4
    scene.world = bpy.data.worlds.new("world")
    scene.world.use_nodes = True
    scene.world.node_tree.nodes["Background"].inputs[1].default_value = 0.5


def render(scene, out):
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False  # Debian's build has no OpenImageDenoise
    scene.render.resolution_x, scene.render.resolution_y = 480, 360
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


for path in args:
    load(path)
    report(path)
    scene = bpy.context.scene
    name = os.path.splitext(os.path.basename(path))[0]
    animated = bool(bpy.data.actions)
    framed = False
    for t in times if animated else [0.0]:
        frame = round(t * scene.render.fps)
        scene.frame_set(frame)
        shown = shown_meshes()
        if animated:
            print("  t = %g (frame %d): shows %s" % (t, frame, [o.name for o in shown]))
        if not shown:
            continue
        if not framed:
            frame_view(scene, shown)
            framed = True
        render(scene, os.path.join(out_dir, "%s_%04d.png" % (name, frame) if animated else "%s.png" % name))
