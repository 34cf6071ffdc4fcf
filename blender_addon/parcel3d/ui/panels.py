"""The "Parcel3D" sidebar tab of the 3D viewport."""

import bpy


class PARCEL3D_PT_assets(bpy.types.Panel):
    bl_label = "Assets"
    bl_idname = "PARCEL3D_PT_assets"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Parcel3D"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.parcel3d
        layout.operator("parcel3d.import_gso", icon="IMPORT")
        layout.prop(settings, "seed")
        layout.operator("parcel3d.classify_selected", icon="MESH_CUBE")
        ob = context.active_object
        if ob is not None and "parcel3d_class" in ob:
            box = layout.box()
            box.label(text=f"{ob.name}: {ob['parcel3d_class']}", icon="CHECKMARK" if ob["parcel3d_class"] == "picked" else "X")
            box.label(text=f"Chamfer-L2  {ob['parcel3d_chamfer']:.4f}")
            box.label(text=f"Normal consistency  {ob['parcel3d_normal_consistency']:.4f}")
            ext = ob.get("parcel3d_extents")
            if ext is not None:
                box.label(text="Box  " + " x ".join(f"{e * 100:.1f}" for e in ext) + " cm")
        row = layout.row(align=True)
        row.prop(settings, "variants_per_model")
        row.operator("parcel3d.make_variants", text="Make Variants", icon="FULLSCREEN_ENTER")


CLASSES = (PARCEL3D_PT_assets,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
