"""The "Parcel3D" sidebar tab of the 3D viewport."""

import bpy


class _SidebarPanel:
    """Every panel lives in the 3D viewport's sidebar, tab "Parcel3D"."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Parcel3D"


class PARCEL3D_PT_assets(_SidebarPanel, bpy.types.Panel):
    bl_label = "Assets"
    bl_idname = "PARCEL3D_PT_assets"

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


class PARCEL3D_PT_damage(_SidebarPanel, bpy.types.Panel):
    bl_label = "Damage"
    bl_idname = "PARCEL3D_PT_damage"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.parcel3d
        row = layout.row(align=True)
        row.prop(settings, "damage_preset", text="")
        row.operator("parcel3d.save_damage_preset", text="", icon="FILE_TICK")
        layout.prop(settings, "damage_override")
        col = layout.column(align=True)
        col.enabled = settings.damage_override
        for name in ("damage_orientation", "damage_height", "damage_mass", "damage_pressure", "damage_bending",
                     "damage_stiffness", "damage_frames", "damage_cells", "damage_smoothing"):
            col.prop(settings, name)
        layout.operator("parcel3d.simulate_damage", icon="PHYSICS")
        ob = context.active_object
        if ob is not None and "parcel3d_frame" in ob:
            box = layout.box()
            box.label(text=f"Frame {ob['parcel3d_frame']}: volume {100 * ob['parcel3d_volume_ratio']:.1f}%")
            box.operator("parcel3d.apply_damage", icon="CHECKMARK")
        elif ob is not None and "parcel3d_impact_face" in ob:
            layout.label(text=f"Damaged: volume {100 * ob['parcel3d_volume_ratio']:.1f}%, "
                              f"impact {ob['parcel3d_impact_face']}")


CLASSES = (PARCEL3D_PT_assets, PARCEL3D_PT_damage)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
