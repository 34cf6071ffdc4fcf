"""Scene panel operators: sample a scene of the plan, load / save a scene spec, preview render."""

import json
from pathlib import Path

import bpy
from bpy.props import StringProperty


def read_spec(path: str, line: int) -> dict:
    """Spec number ``line`` (1-based) of a .jsonl file, or the spec inside a scene's annotations.json."""
    from ..core.errors import ConfigError
    from ..core.spec import parse_spec_line, validate_spec

    p = Path(bpy.path.abspath(path))
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(p, f"cannot read: {exc.strerror or exc}") from None
    if p.suffix == ".jsonl":
        lines = text.splitlines()
        if not 1 <= line <= len(lines):
            raise ConfigError(p, f"has {len(lines)} specs; line {line} does not exist")
        return parse_spec_line(lines[line - 1], f"{p}:{line}")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(p, f"is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    return validate_spec(doc.get("spec", doc), p)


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

    def execute(self, context):
        from ..bl.spec_gui import load_spec
        from ..core.errors import Parcel3DError

        source = context.scene
        settings = source.parcel3d
        try:
            scene = load_spec(read_spec(settings.spec_path, settings.spec_line), context)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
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
        from ..core.manifest import load_manifest
        from ..core.parcel_look import load_pools
        from ..core.scene_plan import ScenePlanner
        from .ops_farm import manifest_file
        from .preferences import output_folder, prefs

        source = context.scene
        settings = source.parcel3d
        release = Path(output_folder(context))
        catalog_path = release / "catalog.json"
        try:
            if not catalog_path.is_file():
                raise Parcel3DError(release, "has no catalog.json: run Plan in the Farm panel first")
            from .props import FROM_MANIFEST

            overrides = [] if settings.scene_preset == FROM_MANIFEST else [f"scenes.preset={settings.scene_preset}"]
            if prefs(context).hdri_folder:
                overrides.append(f'assets.hdri=["{bpy.path.abspath(prefs(context).hdri_folder)}"]')
            manifest = load_manifest(manifest_file(context), overrides)
            catalog = json.loads(catalog_path.read_text(encoding="utf-8"))
            assets = release / "assets"
            pools = load_pools(assets / "textures", assets / "labels", manifest["textures"], manifest["decals"])
            planner = ScenePlanner(catalog, assets / "scaled", manifest, assets / "damaged", pools)
            spec = planner.scene(settings.scene_index)
            scene = load_spec(spec, context)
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

    def execute(self, context):
        from ..bl.spec_gui import spec_from_scene
        from ..core.errors import Parcel3DError
        from ..core.objio import write_text_atomic

        try:
            spec = spec_from_scene(context.scene)
            path = Path(bpy.path.abspath(self.filepath))
            write_text_atomic(path, json.dumps(spec, sort_keys=True) + "\n")
        except (Parcel3DError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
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
        from ..core.scene_outputs import scene_dir_rel
        from .preferences import output_folder

        from ..bl import devices
        from .preferences import prefs

        root = Path(output_folder(context)) / "gui"
        wm = context.window_manager
        wm.progress_begin(0, 1)
        try:
            note = devices.configure_request(prefs(context).render_device)
            spec = spec_from_scene(context.scene)
            render_spec(spec, root, in_file=True)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        if note:
            self.report({"WARNING"}, note)
        rgb = root / scene_dir_rel(spec) / "rgb.png"
        image = bpy.data.images.load(str(rgb), check_existing=False)
        image.name = f"Parcel3D {spec['scene_id']}"
        for area in (context.screen.areas if context.screen else []):
            if area.type == "IMAGE_EDITOR":
                area.spaces.active.image = image
        from ..core.devices import describe

        self.report({"INFO"}, f"Rendered {rgb} on {describe(devices.current())}")
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_sample_scene, PARCEL3D_OT_load_scene_spec, PARCEL3D_OT_save_scene_spec,
           PARCEL3D_OT_render_scene_spec)
