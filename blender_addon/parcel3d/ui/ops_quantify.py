"""Damage panel: Quantify (deformation colours and numbers of the active damaged mesh)."""

import bpy

from .reports import reports_errors


class PARCEL3D_OT_quantify_damage(bpy.types.Operator):
    """Compare the active damaged mesh with its original cuboid: colour its vertices by deformation (red = dent,
    blue = bulge) and show volume ratio, deformed regions and voxel difference"""

    bl_idname = "parcel3d.quantify_damage"
    bl_label = "Quantify"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.type == "MESH" and "parcel3d_frame" not in ob  # not a drop in progress

    @reports_errors
    def execute(self, context):
        try:
            from ..bl.quantify import quantify_object

            summary = quantify_object(context.active_object)
        except ImportError as exc:
            self.report({"ERROR"}, f"Quantify needs {exc.name or 'scikit-learn'} in Blender's Python: install the "
                                   "Parcel3D extension built with its wheels (make addon)")
            return {"CANCELLED"}
        space = getattr(context, "space_data", None)
        if space is not None and space.type == "VIEW_3D" and space.shading.type == "SOLID":
            space.shading.color_type = "VERTEX"  # show the colours right away
        self.report({"INFO"}, f"Volume {100 * summary['volume_ratio']:.1f}%, {len(summary['regions'])} deformed "
                              f"region(s), deepest {summary['max_depth_cm']:.1f} cm, voxel difference "
                              f"{summary['voxel_difference']:.3f}")
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_quantify_damage,)
