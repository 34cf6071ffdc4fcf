"""Scene panel operators: sample a scene of the plan, load / save a scene spec, preview render."""

from pathlib import Path

import bpy
from bpy.props import StringProperty

from .reports import reports_errors


def read_spec(path: str, line: int) -> tuple[dict, Path]:
    """(spec, its release folder): spec number ``line`` (1-based) of a .jsonl file, or the spec
    inside a scene's annotations.json. The release is the folder above holding the asset
    registry, else the add-on's output folder (for specs saved elsewhere)."""
    from ..core.errors import ConfigError
    from ..core.io.jsonfile import loads_strict
    from ..core.layout import find_release
    from ..core.tolerances import MAX_SPECS_BYTES
    from ..core.io.safeio import read_text
    from ..core.scenes.spec import parse_spec_line, validate_spec
    from .preferences import output_folder

    p = Path(bpy.path.abspath(path))
    text = read_text(p, max_bytes=MAX_SPECS_BYTES, what="spec file")
    release = find_release(p) or find_release(output_folder())
    if release is None:
        raise ConfigError(p, "lies in no planned release and the output folder is none either (no "
                             "assets/registry.json): load specs from a release folder")
    if p.suffix == ".jsonl":
        lines = text.splitlines()
        if not 1 <= line <= len(lines):
            raise ConfigError(p, f"has {len(lines)} specs; line {line} does not exist")
        return parse_spec_line(lines[line - 1], f"{p}:{line}"), release
    doc = loads_strict(text, p, "annotations")
    return validate_spec(doc.get("spec", doc) if isinstance(doc, dict) else doc, p), release


def carry_settings(src: bpy.types.Scene, dst: bpy.types.Scene) -> None:
    """The panels' values follow the artist into a newly built scene."""
    for prop in src.parcel3d.bl_rna.properties:
        name = prop.identifier
        if name in ("rna_type", "name") or name.startswith("job_") or prop.is_readonly:
            continue
        value = getattr(src.parcel3d, name)
        setattr(dst.parcel3d, name, tuple(value) if getattr(prop, "array_length", 0) else value)


class PARCEL3D_OT_load_scene_spec(bpy.types.Operator):
    """Rebuild a release scene from its spec in a new scene: rendering it gives the farm's image"""

    bl_idname = "parcel3d.load_scene_spec"
    bl_label = "Load Scene Spec"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return bool(context.scene.parcel3d.spec_path)

    @reports_errors
    def execute(self, context):
        from ..bl.spec_gui import load_spec

        source = context.scene
        settings = source.parcel3d
        scene = load_spec(*read_spec(settings.spec_path, settings.spec_line), context)
        carry_settings(source, scene)
        self.report({"INFO"}, f"Loaded {scene.name}")
        return {"FINISHED"}


class PARCEL3D_OT_sample_scene(bpy.types.Operator):
    """Sample scene i of the plan from the manifest and the output folder's catalog and assets"""

    bl_idname = "parcel3d.sample_scene"
    bl_label = "Sample Scene"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..bl.spec_gui import load_spec
        from ..core.errors import Parcel3DError
        from ..core.scenes.plan import planner_from_release
        from .preferences import output_folder
        from .props import FROM_PLAN

        source = context.scene
        settings = source.parcel3d
        release = Path(output_folder(context))
        try:
            planner = planner_from_release(release)  # the plan's own manifest, preset and assets
            if settings.scene_preset != FROM_PLAN:
                from ..core.config.presets import load_preset
                from ..core.scenes.plan import ScenePlanner

                planner = ScenePlanner(planner.registry, planner.manifest,
                                       load_preset("scenes", settings.scene_preset))
            spec = planner.scene(settings.scene_index)
            scene = load_spec(spec, release, context)
            carry_settings(source, scene)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Sampled {scene.name} ({spec['category']}, {spec['target']['model']})")
        return {"FINISHED"}


class PARCEL3D_OT_save_scene_spec(bpy.types.Operator):
    """Write the loaded scene, with your changes to camera, parcels, lighting and size, as a spec file"""

    bl_idname = "parcel3d.save_scene_spec"
    bl_label = "Save Scene Spec"

    filepath: StringProperty(name="File", subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.jsonl", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return "parcel3d_spec" in context.scene

    def invoke(self, context, event):
        self.filepath = f"{context.scene.name}.jsonl"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    @reports_errors(OSError)
    def execute(self, context):
        from ..bl.spec_gui import spec_from_scene
        from ..core.io.atomic import write_text_atomic
        from ..core.scenes.spec import spec_line

        spec = spec_from_scene(context.scene)
        path = Path(bpy.path.abspath(self.filepath))
        write_text_atomic(path, spec_line(spec))
        self.report({"INFO"}, f"Wrote {path} (render it with: python -m farm render --specs {path} --out DIR)")
        return {"FINISHED"}


class PARCEL3D_OT_render_scene_spec(bpy.types.Operator):
    """Render the loaded scene (with your changes) exactly as the farm would, into the output folder"""

    bl_idname = "parcel3d.render_scene_spec"
    bl_label = "Preview Render"

    @classmethod
    def poll(cls, context):
        return "parcel3d_spec" in context.scene

    def execute(self, context):
        from ..bl.render import render_spec
        from ..bl.spec_gui import spec_from_scene
        from ..core.errors import Parcel3DError
        from ..bl.spec_gui import RELEASE_KEY

        from ..bl import devices
        from .preferences import prefs

        wm = context.window_manager
        wm.progress_begin(0, 1)
        try:
            note = devices.configure_request(prefs(context).render_device)
            spec = spec_from_scene(context.scene)
            release = Path(context.scene[RELEASE_KEY])
            # one folder per edit: a second preview of another edit never overwrites the first
            folder = release / "gui" / f"{spec['scene_id']}-{spec['hash'][:10]}"
            render_spec(spec, release, in_file=True, folder=folder)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        if note:
            self.report({"WARNING"}, note)
        from ..core.layout import RGB

        rgb = folder / RGB
        image = bpy.data.images.load(str(rgb), check_existing=False)
        image.name = f"Parcel3D {spec['scene_id']}"
        for area in (context.screen.areas if context.screen else []):
            if area.type == "IMAGE_EDITOR":
                area.spaces.active.image = image
        from ..core.config.devices import describe

        self.report({"INFO"}, f"Rendered {rgb} on {describe(devices.current())}")
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_sample_scene, PARCEL3D_OT_load_scene_spec, PARCEL3D_OT_save_scene_spec,
           PARCEL3D_OT_render_scene_spec)
