"""Assets and Damage panel operators: import GSO models, classify, scaled variants, drops."""

import bpy
from bpy.props import StringProperty

from ..core.manifest import DEFAULTS


def _select_only(context, objects) -> None:
    """Select ``objects`` (the first becomes active) and nothing else."""
    for ob in context.selected_objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)
    context.view_layer.objects.active = objects[0]


def _cuboid_params():
    from ..core.cuboid import CuboidParams

    return CuboidParams.from_dict(DEFAULTS["catalog"]["cuboid"])


class PARCEL3D_OT_import_gso(bpy.types.Operator):
    """Import Google Scanned Objects models (a model folder, or a folder of model folders and zips)"""

    bl_idname = "parcel3d.import_gso"
    bl_label = "Import GSO Models"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH",
                              description="A GSO model folder, or a GSO root holding model folders and zips")
    filter_folder: bpy.props.BoolProperty(default=True, options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ..bl.gso_import import import_model
        from ..core.errors import Parcel3DError
        from ..core.gso import discover

        if not self.directory:
            self.report({"ERROR"}, "No folder given")
            return {"CANCELLED"}
        try:
            sources = discover(self.directory)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        imported, failed = [], []
        wm = context.window_manager
        wm.progress_begin(0, max(1, len(sources)))
        try:
            for i, source in enumerate(sources):
                try:
                    ob, model = import_model(source)
                    imported.append(ob)
                    for w in model.warnings:
                        self.report({"WARNING"}, f"{model.name}: {w}")
                except Parcel3DError as exc:
                    failed.append(str(exc))
                    self.report({"WARNING"}, str(exc))
                wm.progress_update(i + 1)
        finally:
            wm.progress_end()
        if not imported:
            self.report({"ERROR"}, f"No model imported from {self.directory}" + (f": {failed[0]}" if failed else ""))
            return {"CANCELLED"}
        _select_only(context, imported)
        self.report({"INFO"}, f"Imported {len(imported)} model(s), {len(failed)} skipped")
        return {"FINISHED"}


class PARCEL3D_OT_classify_selected(bpy.types.Operator):
    """Score the selected meshes against their cuboid and classify them (picked / removed / distractor)"""

    bl_idname = "parcel3d.classify_selected"
    bl_label = "Classify Selected"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return any(ob.type == "MESH" for ob in context.selected_objects)

    def execute(self, context):
        from ..bl.classify import classify_object
        from ..core.errors import Parcel3DError

        params, seed = _cuboid_params(), context.scene.parcel3d.seed
        counts = {}
        for ob in [o for o in context.selected_objects if o.type == "MESH"]:
            try:
                result = classify_object(ob, params, seed)
            except Parcel3DError as exc:
                self.report({"WARNING"}, str(exc))
                continue
            counts[result["class"]] = counts.get(result["class"], 0) + 1
        if not counts:
            self.report({"ERROR"}, "No selected mesh could be scored")
            return {"CANCELLED"}
        self.report({"INFO"}, ", ".join(f"{n} {c}" for c, n in sorted(counts.items())))
        return {"FINISHED"}


class PARCEL3D_OT_make_variants(bpy.types.Operator):
    """Make scaled copies of the active model with the farm's seeded per-axis factors"""

    bl_idname = "parcel3d.make_variants"
    bl_label = "Make Scaled Variants"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.type == "MESH"

    def execute(self, context):
        from ..bl.variants import make_variants
        from ..core.errors import Parcel3DError
        from ..core.variants import VariantParams

        settings = context.scene.parcel3d
        params = VariantParams.from_dict({**DEFAULTS["variants"], "per_model": settings.variants_per_model})
        try:
            made = make_variants(context.active_object, settings.seed, params, _cuboid_params())
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Made {len(made)} variants of {context.active_object.name}")
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_import_gso, PARCEL3D_OT_classify_selected, PARCEL3D_OT_make_variants)



def _damage_window():
    d = DEFAULTS["damage"]
    return d["volume_min"], d["volume_max"]


class PARCEL3D_OT_simulate_damage(bpy.types.Operator):
    """Drop the active box onto the ground (cloth with pressure); the timeline plays the drop and stops on the
    chosen frame"""

    bl_idname = "parcel3d.simulate_damage"
    bl_label = "Simulate Impact"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.type == "MESH" and "parcel3d_frame" not in ob

    def execute(self, context):
        from ..bl.damage_gui import simulate_impact
        from ..core.errors import Parcel3DError
        from .damage_presets import load, with_overrides

        settings = context.scene.parcel3d
        source = context.active_object
        try:
            preset = with_overrides(load(settings.damage_preset), settings)
            drop = simulate_impact(source, preset, settings.seed, _damage_window())
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _select_only(context, [drop])
        self.report({"INFO"}, f"Frame {drop['parcel3d_frame']}: volume ratio {drop['parcel3d_volume_ratio']:.3f}")
        return {"FINISHED"}


class PARCEL3D_OT_apply_damage(bpy.types.Operator):
    """Keep the chosen frame of the drop as a damaged mesh in the original box's pose"""

    bl_idname = "parcel3d.apply_damage"
    bl_label = "Apply Damage"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and "parcel3d_frame" in ob

    def execute(self, context):
        from ..bl.damage_gui import apply_damage
        from .damage_presets import load, with_overrides

        settings = context.scene.parcel3d
        preset = with_overrides(load(settings.damage_preset), settings)
        damaged = apply_damage(context.active_object, preset, settings.seed)
        _select_only(context, [damaged])
        self.report({"INFO"}, f"{damaged.name}: volume ratio {damaged['parcel3d_volume_ratio']:.3f}, "
                              f"impact on {damaged['parcel3d_impact_face']}")
        return {"FINISHED"}


class PARCEL3D_OT_save_damage_preset(bpy.types.Operator):
    """Save the current damage settings as a user preset (shipped presets stay read-only)"""

    bl_idname = "parcel3d.save_damage_preset"
    bl_label = "Save Preset"

    name: StringProperty(name="Name", default="my_preset")

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        from ..core.errors import Parcel3DError
        from ..core.presets import USER_PREFIX
        from .damage_presets import load, with_overrides
        from .presets_store import save

        settings = context.scene.parcel3d
        try:
            path = save("damage", self.name, with_overrides(load(settings.damage_preset), settings))
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        settings.damage_preset = USER_PREFIX + self.name
        self.report({"INFO"}, f"Saved {path}")
        return {"FINISHED"}


CLASSES = CLASSES + (PARCEL3D_OT_simulate_damage, PARCEL3D_OT_apply_damage, PARCEL3D_OT_save_damage_preset)

