"""Imports a vinecs glb into Blender headless, plays its animation and writes the
evaluated mesh (armature skinning plus shape keys, as Blender shows it) at the frames
asked for, in glTF's axes (Y up, metres) and the glb's vertex order.

Run:
    blender -b --factory-startup --python-exit-code 1 --python tools/blender_pose_check.py -- \
        character.glb out.json 0,3,7

`out.json` is {"fps": f, "frames": {"0": [[x, y, z], ...], ...}}. Animation frame k of
the glb (time k / fps) is Blender frame k: the scene's frame rate is set to the glb's
before the import, so every sampled time lands on a whole frame.
"""
import json
import struct
import sys

import numpy as np

# Debian's Blender 3.4 glTF importer uses numpy.bool, removed in numpy 1.24: restore the
# alias before the importer runs.
if not hasattr(np, "bool"):
    np.bool = bool

import bpy


def glb_json(path):
    with open(path, "rb") as f:
        magic, _version, _length = struct.unpack("<III", f.read(12))
        if magic != 0x46546C67:
            raise SystemExit(f"{path}: not a glb file")
        chunk_len, chunk_type = struct.unpack("<II", f.read(8))
        return json.loads(f.read(chunk_len))


def animation_fps(doc):
    """Frames per second of the glb's first animation (samples are evenly spaced)."""
    anim = doc["animations"][0]
    acc = doc["accessors"][anim["samplers"][0]["input"]]
    count, end = acc["count"], acc["max"][0]
    return (count - 1) / end if count > 1 and end > 0 else 25.0


def main():
    args = sys.argv[sys.argv.index("--") + 1 :]
    glb, out_path, frames = args[0], args[1], [int(f) for f in args[2].split(",")]
    fps = animation_fps(glb_json(glb))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    # Blender's frame rate is fps / fps_base; keep it exact for non-integer rates.
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps
    bpy.ops.import_scene.gltf(filepath=glb)
    meshes = [o for o in scene.objects if o.type == "MESH"]
    if len(meshes) != 1:
        raise SystemExit(f"{glb}: expected one mesh object, Blender made {len(meshes)}")
    obj = meshes[0]
    result = {"fps": fps, "vertices": len(obj.data.vertices), "frames": {}}
    for f in frames:
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        mesh = ev.to_mesh()
        world = obj.matrix_world
        pts = []
        for v in mesh.vertices:
            p = world @ v.co
            # Blender is Z up; glTF is Y up: (x, y, z)_gltf = (x, z, -y)_blender.
            pts.append([p.x, p.z, -p.y])
        ev.to_mesh_clear()
        result["frames"][str(f)] = pts
    with open(out_path, "w") as fh:
        json.dump(result, fh)


main()
