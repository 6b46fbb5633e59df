"""Imports a vinecs glb into Blender headless and prints its mesh, shape keys, armature,
actions and the evaluated mesh extents at a few frames.
Run: blender -b --python tools/blender_import_check.py -- character.glb"""
import numpy as np
np.bool = bool  # Blender 3.4's glTF importer uses numpy.bool, removed in numpy 1.24
import bpy, sys, json
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=sys.argv[-1])
out = {}
for o in bpy.context.scene.objects:
    if o.type == 'MESH':
        keys = o.data.shape_keys.key_blocks if o.data.shape_keys else []
        out[o.name] = {"verts": len(o.data.vertices), "shape_keys": len(keys)}
out["armatures"] = sum(1 for o in bpy.context.scene.objects if o.type == 'ARMATURE')
out["actions"] = len(bpy.data.actions)
print("RESULT", json.dumps(out))
dg = bpy.context.evaluated_depsgraph_get()
scene = bpy.context.scene
for f in [1, 60, 125, 250]:
    scene.frame_set(f)
    dg = bpy.context.evaluated_depsgraph_get()
    for o in scene.objects:
        if o.type == 'MESH':
            m = o.evaluated_get(dg).to_mesh()
            zs = [(o.matrix_world @ v.co) for v in m.vertices]
            lo = [min(p[i] for p in zs) for i in range(3)]; hi = [max(p[i] for p in zs) for i in range(3)]
            print("FRAME", f, [round(h - l, 3) for l, h in zip(lo, hi)])
