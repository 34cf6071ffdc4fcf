"""Asset operators: import GSO models, classify objects, make scaled variants."""

import bpy
from bpy.props import StringProperty

from ..core.manifest import DEFAULTS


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
                        self.report({"WARNING"}, w)
                except Parcel3DError as exc:
                    failed.append(str(exc))
                    self.report({"WARNING"}, str(exc))
                wm.progress_update(i + 1)
        finally:
            wm.progress_end()
        if not imported:
            self.report({"ERROR"}, f"No model imported from {self.directory}" + (f": {failed[0]}" if failed else ""))
            return {"CANCELLED"}
        for ob in context.selected_objects:
            ob.select_set(False)
        for ob in imported:
            ob.select_set(True)
        context.view_layer.objects.active = imported[0]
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


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
