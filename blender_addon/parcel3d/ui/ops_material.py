"""Material panel operators: cardboard on selected objects, decals on the active face, bake a set."""

import bpy

from .reports import reports_errors


def _label_set(seed: int = 0):
    """The project's label set, drawn at first use into the data folder."""
    from ..core.look.labels import write_label_set
    from .preferences import data_folder

    folder = data_folder("labels")
    return folder, write_label_set(folder, seed)


class PARCEL3D_OT_apply_cardboard(bpy.types.Operator):
    """Give the selected meshes the cardboard shader, drawn from the chosen preset and variation"""

    bl_idname = "parcel3d.apply_cardboard"
    bl_label = "Apply Cardboard"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return any(ob.type == "MESH" for ob in context.selected_objects)

    def execute(self, context):
        from ..bl.look_gui import apply_cardboard
        from ..core.look.cardboard import node_inputs, sample_parameters
        from ..core.errors import Parcel3DError
        from .presets_store import load

        settings = context.scene.parcel3d
        try:
            preset = load("cardboard", settings.cardboard_preset)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        params = sample_parameters([preset], settings.seed, settings.cardboard_index)
        meshes = [ob for ob in context.selected_objects if ob.type == "MESH"]
        for ob in meshes:
            apply_cardboard(ob, params, node_inputs(params))
        self.report({"INFO"}, f"Cardboard '{preset['_name']}' #{settings.cardboard_index} on {len(meshes)} object(s)")
        return {"FINISHED"}


class PARCEL3D_OT_add_decal(bpy.types.Operator):
    """Paint a label or logo onto the active face (select one in Edit Mode), inside its edges"""

    bl_idname = "parcel3d.add_decal"
    bl_label = "Add Decal"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.type == "MESH" and len(ob.data.uv_layers) > 0

    def execute(self, context):
        from ..bl.look_gui import active_face, add_decal, decal_record, local_box
        from ..core.errors import Parcel3DError

        ob = context.active_object
        settings = context.scene.parcel3d
        scale = tuple(ob.scale)
        if any(abs(v - 1.0) > 1e-4 for v in scale):  # decals are sized in metres on the mesh's own box
            self.report({"ERROR"}, f"{ob.name} has an unapplied scale {tuple(round(v, 3) for v in scale)}: the decal "
                                   "would be stretched; apply the scale first (Object > Apply > Scale)")
            return {"CANCELLED"}
        was_edit = ob.mode == "EDIT"
        if was_edit:
            bpy.ops.object.mode_set(mode="OBJECT")  # the mesh data is only current outside Edit Mode
        try:
            folder, labels = _label_set()
            kind = settings.decal_kind
            art = [i for i in labels["items"] if i["kind"] == kind]
            item = art[settings.decal_artwork % len(art)]
            box, extents = local_box(ob)
            face = active_face(ob, box)
            record = decal_record(kind, str(folder / item["file"]), item["size"][0] / item["size"][1], face, extents,
                                  tuple(settings.decal_offset), settings.decal_rotation, settings.decal_scale,
                                  where=ob.name)
            add_decal(ob, record)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            if was_edit:
                bpy.ops.object.mode_set(mode="EDIT")
        self.report({"INFO"}, f"{kind} decal on face {face} of {ob.name}")
        return {"FINISHED"}


class PARCEL3D_OT_clear_decals(bpy.types.Operator):
    """Remove every decal painted on the active object"""

    bl_idname = "parcel3d.clear_decals"
    bl_label = "Clear Decals"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.get("parcel3d_decals", "[]") != "[]"

    @reports_errors
    def execute(self, context):
        from ..bl.look_gui import clear_decals

        clear_decals(context.active_object)
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_apply_cardboard, PARCEL3D_OT_add_decal, PARCEL3D_OT_clear_decals)
