"""Assets and Damage panel operators: import GSO models, classify, scaled variants, drops."""

from pathlib import Path

import bpy
from bpy.props import StringProperty

from .reports import reports_errors


def _select_only(context, objects) -> None:
    """Select ``objects`` (the first becomes active) and nothing else."""
    for ob in context.selected_objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)
    context.view_layer.objects.active = objects[0]


def _free_x(context) -> float:
    """Where the next imported model may start along +X: past every object of the scene."""
    import numpy as np

    ends = [max((np.array(ob.matrix_world) @ np.append(c[:], 1.0))[0] for c in ob.bound_box)
            for ob in context.scene.objects if ob.type == "MESH"]
    return max(ends) + 0.1 if ends else 0.0


def _place_beside(ob, x: float, gap: float = 0.1) -> float:
    """Move ``ob`` along +X so its bounding box starts at ``x``; return where the next one may start."""
    xs = [c[0] for c in ob.bound_box]
    ob.location.x += x - min(xs)
    return x + (max(xs) - min(xs)) + gap


def _cuboid_params(context):
    from .recipe import gui_recipe_and_origin

    return gui_recipe_and_origin(context)[0].catalog.cuboid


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
        from ..core.catalog.gso import discover

        if not self.directory:
            self.report({"ERROR"}, "No folder given")
            return {"CANCELLED"}
        try:
            sources = discover(self.directory)
        except Parcel3DError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        from .preferences import data_folder

        imported, failed = [], []
        wm = context.window_manager
        wm.progress_begin(0, max(1, len(sources)))
        x = _free_x(context)
        try:
            for i, source in enumerate(sources):
                try:
                    ob, model = import_model(source, data_folder("extracted"))
                    x = _place_beside(ob, x)  # side by side along +X, never piled up at the origin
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

        from .recipe import gui_seed

        params, seed = _cuboid_params(context), gui_seed(context)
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

    @reports_errors
    def execute(self, context):
        from ..bl.variants import make_variants
        from .recipe import gui_recipe

        settings = context.scene.parcel3d
        recipe = gui_recipe(context).with_values({"variants.per_model": settings.variants_per_model})
        made = make_variants(context.active_object, recipe.seed, recipe.variants, recipe.catalog.cuboid)
        self.report({"INFO"}, f"Made {len(made)} variants of {context.active_object.name}")
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_import_gso, PARCEL3D_OT_classify_selected, PARCEL3D_OT_make_variants)



class PARCEL3D_OT_simulate_damage(bpy.types.Operator):
    """Drop the active box onto rigid ground with the damage preset: the farm's own pipeline (retries, volume
    window, quality gates), shown as <name>_drop. Esc stops it"""

    bl_idname = "parcel3d.simulate_damage"
    bl_label = "Simulate Impact"
    bl_options = {"REGISTER", "UNDO"}

    _timer = None
    _steps = None

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.type == "MESH" and "parcel3d_damage" not in ob

    def _start(self, context):
        from ..bl.damage_gui import damage_input
        from ..bl.damage import damage_steps
        from ..core import layout
        from .damage_presets import load, with_overrides
        from .preferences import output_folder
        from .recipe import gui_recipe

        settings = context.scene.parcel3d
        recipe = gui_recipe(context)
        self._release = Path(output_folder(context))
        self._source = context.active_object
        preset = with_overrides(load(settings.damage_preset), settings)
        self._item = damage_input(self._source, self._release, recipe)
        self._out = self._release / layout.DAMAGED
        self._steps = damage_steps(self._item, out=self._out, preset=preset, settings=recipe.damage, seed=recipe.seed)

    def _finish(self, context, record) -> set:
        from ..bl.damage_gui import remove_previews, show_result
        from ..core.damage.steps import item_folder

        remove_previews(self._source)
        drop = show_result(self._source, item_folder(self._out, self._item), record)
        _select_only(context, [drop])
        self.report({"INFO"}, f"Frame {record['frame']}: volume ratio {record['volume_ratio']:.3f}, impact on "
                              f"{record['impact']['face']} ({len(record['attempts'])} tries)")
        return {"FINISHED"}

    @reports_errors
    def execute(self, context):
        """Without a window (scripts, tests): run to the end, blocking."""
        self._start(context)
        while True:
            try:
                next(self._steps)
            except StopIteration as done:
                return self._finish(context, done.value)

    @reports_errors
    def invoke(self, context, event):
        from .reports import begin_modal

        self._start(context)
        return begin_modal(self, context, 0.05)

    def modal(self, context, event):
        import time

        from ..core.errors import Parcel3DError

        if event.type == "ESC":
            self._steps.close()  # the drop's own scene is removed; the artist's file is as it was
            self._cleanup(context)
            self.report({"WARNING"}, "Simulate Impact: stopped")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        end = time.perf_counter() + 0.1  # a tenth of a second of simulation per tick keeps the UI live
        try:
            while time.perf_counter() < end:
                attempt, frame, frames = next(self._steps)
                context.window_manager.progress_update(int(1000 * frame / frames))
                context.workspace.status_text_set(f"Simulate Impact: try {attempt + 1}, frame {frame}/{frames} "
                                                  "(Esc stops)")
        except StopIteration as done:
            self._cleanup(context)
            return self._finish(context, done.value)
        except Parcel3DError as exc:
            self._cleanup(context)
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"RUNNING_MODAL"}

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)


class PARCEL3D_OT_apply_damage(bpy.types.Operator):
    """Keep the simulated result (<name>_drop) as <name>_damaged: the very mesh, volume and impact the panel shows"""

    bl_idname = "parcel3d.apply_damage"
    bl_label = "Apply Damage"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and ob.get("parcel3d_damage") == "preview"

    @reports_errors
    def execute(self, context):
        from ..bl.damage_gui import apply_damage

        damaged = apply_damage(context.active_object)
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

    @reports_errors
    def execute(self, context):
        from ..core.config.presets import USER_PREFIX
        from .damage_presets import load, with_overrides
        from .presets_store import save

        settings = context.scene.parcel3d
        path = save("damage", self.name, with_overrides(load(settings.damage_preset), settings))
        settings.damage_preset = USER_PREFIX + self.name
        self.report({"INFO"}, f"Saved {path}")
        return {"FINISHED"}


CLASSES = CLASSES + (PARCEL3D_OT_simulate_damage, PARCEL3D_OT_apply_damage, PARCEL3D_OT_save_damage_preset)

