"""The "Parcel3D" sidebar tab of the 3D viewport, its panels in pipeline order."""

from pathlib import Path

import bpy


def _preset_row(layout, settings, prop: str, kind: str, save_op: str | None = None) -> None:
    """A preset menu with import / export (and save) buttons."""
    row = layout.row(align=True)
    row.prop(settings, prop, text="")
    if save_op:
        row.operator(save_op, text="", icon="FILE_TICK")
    row.operator("parcel3d.import_preset", text="", icon="IMPORT").kind = kind
    row.operator("parcel3d.export_preset", text="", icon="EXPORT").kind = kind


class _SidebarPanel:
    """Every panel lives in the 3D viewport's sidebar, tab "Parcel3D"."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Parcel3D"


class PARCEL3D_PT_assets(_SidebarPanel, bpy.types.Panel):
    bl_label = "Assets"
    bl_idname = "PARCEL3D_PT_assets"
    bl_order = 0

    def draw(self, context):
        layout = self.layout
        settings = context.scene.parcel3d
        layout.operator("parcel3d.import_gso", icon="IMPORT")
        row = layout.row(align=True)
        row.prop(settings, "use_own_seed", text="")
        sub = row.row(align=True)
        sub.enabled = settings.use_own_seed
        if settings.use_own_seed:
            sub.prop(settings, "seed")
        else:
            from .recipe import gui_recipe_and_origin

            recipe, origin = gui_recipe_and_origin(context)
            sub.label(text=f"Seed {recipe.seed} ({Path(origin).name or origin})")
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


def _quantified_box(layout, ob) -> None:
    """The numbers of the last Quantify on ``ob``."""
    import json

    q = json.loads(ob["parcel3d_quantified"])
    box = layout.box()
    box.label(text=f"Volume {100 * q['volume_ratio']:.1f}% · voxel difference {q['voxel_difference']:.3f}",
              icon="MOD_PHYSICS")
    box.label(text=f"Deformed {q['deformed_percent']:.1f}% of the surface, deepest {q['max_depth_cm']:.1f} cm")
    for k, r in enumerate(q["regions"][:5]):
        box.label(text=f"Region {k + 1}: {r['location']} {'/'.join(r['faces'])}, {r['depth_cm']:.1f} cm deep, "
                       f"{r['area_cm2']:.0f} cm²")
    if len(q["regions"]) > 5:
        box.label(text=f"... {len(q['regions']) - 5} more region(s)")
    box.label(text=f"Colours: red dent, blue bulge, ±{q['colour_range_cm']:.1f} cm", icon="GROUP_VCOL")


class PARCEL3D_PT_damage(_SidebarPanel, bpy.types.Panel):
    bl_label = "Damage"
    bl_idname = "PARCEL3D_PT_damage"
    bl_order = 1

    def draw(self, context):
        layout = self.layout
        settings = context.scene.parcel3d
        _preset_row(layout, settings, "damage_preset", "damage", "parcel3d.save_damage_preset")
        layout.label(text=f"Mechanism: {settings.damage_mechanism}")
        layout.prop(settings, "damage_override")
        col = layout.column(align=True)
        col.enabled = settings.damage_override
        own = {"drop": ("damage_orientation", "damage_height", "damage_frames"),
               "crush": ("damage_face", "damage_compression"),
               "impact": ("damage_face", "damage_tool", "damage_depth", "damage_tool_size", "damage_puncture"),
               "sequence": ("damage_hits",)}
        # a sequence's hits keep their own presets' board and smoothing; it sets their number and resolution
        common = {"sequence": ("damage_cells",), "surface": ()}.get(settings.damage_mechanism, (
            "damage_mass", "damage_pressure", "damage_bending", "damage_stiffness", "damage_cells", "damage_smoothing"))
        if settings.damage_mechanism == "surface":  # marks are made on the intact board only
            common = ("damage_water", "damage_scuff", "damage_torn") + common
        for name in own.get(settings.damage_mechanism, ()) + common:
            col.prop(settings, name)
        layout.operator("parcel3d.simulate_damage", icon="PHYSICS")
        ob = context.active_object
        if ob is not None and ob.get("parcel3d_damage") == "preview":
            box = layout.box()
            box.label(text=f"Frame {ob['parcel3d_frame']}: volume {100 * ob['parcel3d_volume_ratio']:.1f}%, "
                           f"impact {ob['parcel3d_impact_face']}")
            box.operator("parcel3d.apply_damage", icon="CHECKMARK")
        elif ob is not None and ob.get("parcel3d_damage") == "applied":
            layout.label(text=f"Damaged: volume {100 * ob['parcel3d_volume_ratio']:.1f}%, "
                              f"impact {ob['parcel3d_impact_face']}")
        layout.operator("parcel3d.quantify_damage", icon="GROUP_VCOL")
        if ob is not None and "parcel3d_quantified" in ob:
            _quantified_box(layout, ob)


def _cardboard_node(ob):
    if ob is None or ob.active_material is None or ob.active_material.node_tree is None:
        return None
    node = ob.active_material.node_tree.nodes.get("Cardboard")
    return node if node is not None and node.type == "GROUP" else None


class PARCEL3D_PT_material(_SidebarPanel, bpy.types.Panel):
    bl_label = "Material"
    bl_idname = "PARCEL3D_PT_material"
    bl_order = 2

    def draw(self, context):
        layout = self.layout
        settings = context.scene.parcel3d
        ob = context.active_object
        _preset_row(layout, settings, "cardboard_preset", "cardboard")
        row = layout.row(align=True)
        row.prop(settings, "cardboard_index")
        row.operator("parcel3d.apply_cardboard", text="Apply", icon="MATERIAL")
        node = _cardboard_node(ob)
        if node is not None:
            box = layout.box()
            box.label(text="Cardboard Shader", icon="NODE_MATERIAL")
            col = box.column(align=True)
            for sock in node.inputs:
                if sock.name != "Vector":
                    col.prop(sock, "default_value", text=sock.name)
        layout.separator()
        layout.label(text="Decals", icon="IMAGE_RGB_ALPHA")
        layout.prop(settings, "decal_kind", text="")
        col = layout.column(align=True)
        for name in ("decal_artwork", "decal_offset", "decal_rotation", "decal_scale"):
            col.prop(settings, name)
        row = layout.row(align=True)
        row.operator("parcel3d.add_decal", icon="ADD")
        row.operator("parcel3d.clear_decals", text="", icon="TRASH")
        layout.separator()
        layout.label(text="Texture Set", icon="TEXTURE")
        row = layout.row(align=True)
        row.prop(settings, "bake_count")
        row.prop(settings, "bake_size")
        layout.operator("parcel3d.farm_job", text="Bake Textures", icon="RENDER_STILL").kind = "textures"


class PARCEL3D_PT_scene(_SidebarPanel, bpy.types.Panel):
    bl_label = "Scene"
    bl_idname = "PARCEL3D_PT_scene"
    bl_order = 3

    def draw(self, context):
        import json

        layout = self.layout
        settings = context.scene.parcel3d
        _preset_row(layout, settings, "scene_preset", "scenes")
        row = layout.row(align=True)
        row.prop(settings, "scene_index")
        row.operator("parcel3d.sample_scene", icon="SCENE_DATA")
        layout.separator()
        layout.prop(settings, "spec_path")
        row = layout.row(align=True)
        row.prop(settings, "spec_line")
        row.operator("parcel3d.load_scene_spec", text="Load", icon="FILE_FOLDER")
        if "parcel3d_spec" in context.scene:
            spec = json.loads(context.scene["parcel3d_spec"])
            box = layout.box()
            box.label(text=f"{spec['scene_id']}: {spec['category']}", icon="OUTLINER_OB_CAMERA")
            box.label(text=f"{spec['target']['model']}, {spec['texture']['kind']}, {len(spec['decals'])} decals")
            row = box.row(align=True)
            row.operator("parcel3d.render_scene_spec", icon="RENDER_STILL")
            row.operator("parcel3d.save_scene_spec", text="Save Spec", icon="FILE_TICK")


class PARCEL3D_PT_farm(_SidebarPanel, bpy.types.Panel):
    bl_label = "Farm"
    bl_idname = "PARCEL3D_PT_farm"
    bl_order = 4

    def draw(self, context):
        from .preferences import output_folder

        layout = self.layout
        settings = context.scene.parcel3d
        layout.prop(settings, "manifest_path")
        row = layout.row(align=True)
        row.prop(settings, "shard")
        row.prop(settings, "num_shards")
        from .ops_farm import runner

        run = runner(context)
        if run is None:
            layout.label(text="No farm: install the add-on from its zip, or set a Parcel3D checkout in the "
                              "preferences", icon="ERROR")
        row = layout.row(align=True)
        row.operator("parcel3d.farm_job", text="Plan", icon="PRESET").kind = "plan"
        row.operator("parcel3d.farm_job", text="Render Shard", icon="RENDER_ANIMATION").kind = "render"
        if settings.job_running:
            row = layout.row(align=True)
            row.progress(factor=settings.job_progress, type="BAR", text=f"{settings.job_label} "
                                                                         f"{100 * settings.job_progress:.0f}%")
            row.operator("parcel3d.cancel_job", text="", icon="CANCEL")
        layout.label(text=output_folder(context), icon="FOLDER_REDIRECT")
        layout.operator("parcel3d.open_release_folder", icon="FILEBROWSER")


CLASSES = (PARCEL3D_PT_assets, PARCEL3D_PT_damage, PARCEL3D_PT_material, PARCEL3D_PT_scene, PARCEL3D_PT_farm)


register, unregister = bpy.utils.register_classes_factory(CLASSES)
