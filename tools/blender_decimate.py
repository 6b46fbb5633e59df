"""Decimate a PLY mesh headless in Blender (its Decimate modifier, collapse), keeping the
axes: a smaller copy of a capture's true template for tools/lbs_bounds.py and
`vinecs rig --template`.

Run:
    blender -b --python tools/blender_decimate.py -- IN.ply OUT.ply VERTICES
"""
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:]
src, dst, target = args[0], args[1], int(args[2])
bpy.ops.wm.read_factory_settings(use_empty=True)
# Import and export with the same (default) axes, so the coordinates come back unchanged.
bpy.ops.import_mesh.ply(filepath=src)
obj = bpy.context.selected_objects[0]
bpy.context.view_layer.objects.active = obj
modifier = obj.modifiers.new("decimate", "DECIMATE")
modifier.decimate_type = "COLLAPSE"
modifier.ratio = min(1.0, target / len(obj.data.vertices))
bpy.ops.object.modifier_apply(modifier=modifier.name)
bpy.ops.export_mesh.ply(filepath=dst, use_normals=False, use_uv_coords=False,
                        use_colors=False, use_selection=True)
print(f"{src}: {len(obj.data.vertices)} vertices, {len(obj.data.polygons)} faces -> {dst}")
