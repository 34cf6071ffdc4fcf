"""Preset import / export for every preset kind (damage, cardboard, scenes)."""

import bpy
from bpy.props import EnumProperty, StringProperty

from .reports import reports_errors

_KINDS = [("damage", "Damage", ""), ("cardboard", "Cardboard", ""), ("scenes", "Scenes", "")]
_SETTING = {"damage": "damage_preset", "cardboard": "cardboard_preset", "scenes": "scene_preset"}


class PARCEL3D_OT_import_preset(bpy.types.Operator):
    """Validate a preset JSON file and add it to your user presets"""

    bl_idname = "parcel3d.import_preset"
    bl_label = "Import Preset"

    kind: EnumProperty(name="Kind", items=_KINDS)
    filepath: StringProperty(name="File", subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    @reports_errors
    def execute(self, context):
        from .presets_store import import_file

        key = import_file(self.kind, bpy.path.abspath(self.filepath))
        setattr(context.scene.parcel3d, _SETTING[self.kind], key)
        self.report({"INFO"}, f"Imported {self.kind} preset {key}")
        return {"FINISHED"}


class PARCEL3D_OT_export_preset(bpy.types.Operator):
    """Write the selected preset to a JSON file (what `python -m farm` takes as a preset path)"""

    bl_idname = "parcel3d.export_preset"
    bl_label = "Export Preset"

    kind: EnumProperty(name="Kind", items=_KINDS)
    filepath: StringProperty(name="File", subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def invoke(self, context, event):
        key = getattr(context.scene.parcel3d, _SETTING[self.kind])
        self.filepath = key.split(":")[-1] + ".json"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    @reports_errors(OSError, message=lambda self, exc: f"{self.filepath}: {exc}")
    def execute(self, context):
        from .presets_store import export_file

        key = getattr(context.scene.parcel3d, _SETTING[self.kind])
        from .props import FROM_PLAN

        if key == FROM_PLAN:
            self.report({"ERROR"}, "Choose a scene preset to export (not 'From Plan')")
            return {"CANCELLED"}
        path = export_file(self.kind, key, bpy.path.abspath(self.filepath))
        self.report({"INFO"}, f"Wrote {path}")
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_import_preset, PARCEL3D_OT_export_preset)
