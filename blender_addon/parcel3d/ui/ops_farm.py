"""Farm panel operators: plan, render a shard, bake the texture set (background jobs), open the folder."""

from pathlib import Path

import bpy
from bpy.props import EnumProperty

_JOBS: dict[str, object] = {}  # the one running job, by key "job"
_CANCEL = {"requested": False}


def runner(context):
    """How this session runs farm jobs (jobs.find_runner), or None."""
    from .jobs import find_runner
    from .preferences import prefs

    return find_runner(prefs(context).checkout, bpy.app.binary_path)


def manifest_file(context) -> str:
    """The Farm panel's manifest, or a checkout's demo recipe (the bundled farm: the paper defaults)."""
    chosen = context.scene.parcel3d.manifest_path
    if chosen:
        return bpy.path.abspath(chosen)
    run = runner(context)
    demo = None if run is None else run.root / "recipes" / "demo.json"
    if run is not None and run.kind == "checkout" and demo.is_file():
        return str(demo)
    return ""


def job_argv(kind: str, context) -> list[str]:
    """The farm command line of a job, from the panels and the preferences."""
    from .preferences import output_folder, prefs

    from ..core import layout

    p, settings = prefs(context), context.scene.parcel3d
    out = output_folder(context)
    manifest = manifest_file(context)
    common = ["--manifest", manifest] if manifest else []
    sets = []
    if p.gso_roots:
        roots = [bpy.path.abspath(r.strip()) for r in p.gso_roots.split(";") if r.strip()]
        sets += ["--set", "assets.gso=[" + ",".join(f'"{r}"' for r in roots) + "]"]
    if p.hdri_folder:
        sets += ["--set", f'assets.hdri=["{bpy.path.abspath(p.hdri_folder)}"]']
    workers = ["--workers", str(p.workers)]
    if kind == "plan":
        return ["plan", "--out", out, "--num-shards", str(settings.num_shards), *common, *sets, *workers]
    if kind == "render":
        return ["render", "--out", out, "--shard", str(settings.shard), "--num-shards", str(settings.num_shards),
                "--set", f"render.device={p.render_device}", *workers]
    return ["textures", "--out", str(Path(out) / layout.TEXTURES), "--count", str(settings.bake_count),
            "--size", str(settings.bake_size), "--seed", str(settings.seed), *common, *workers]


class PARCEL3D_OT_farm_job(bpy.types.Operator):
    """Run a farm command in the background with a progress bar (Esc or Cancel stops it; finished work is kept)"""

    bl_idname = "parcel3d.farm_job"
    bl_label = "Run Farm Job"

    kind: EnumProperty(name="Job", items=[("plan", "Plan", "Catalog, variants, damage, boards, then every spec"),
                                          ("render", "Render Shard", "Render the chosen shard of the plan"),
                                          ("textures", "Bake Textures", "Bake the cardboard texture set")])

    _timer = None

    @classmethod
    def poll(cls, context):
        return "job" not in _JOBS and runner(context) is not None

    def _start(self, context):
        from .jobs import Job
        from .preferences import data_folder, output_folder
        from .presets_store import user_root

        run = runner(context)
        log = Path(output_folder(context)) / "logs" / f"gui-{self.kind}.log"
        # The job's Blender sessions reset to factory settings; with an extensions folder of their own,
        # that reset cannot uninstall this session's extension wheels (see farm/__init__.py).
        env = {"PARCEL3D_USER_PRESETS": str(user_root()), **dict(run.env),
               "BLENDER_USER_EXTENSIONS": str(data_folder("farm", "blender-extensions", context=context))}
        job = Job(self.kind, run.argv(*job_argv(self.kind, context)), log, env=env)
        job.start(run.root if run.kind == "checkout" else Path(output_folder(context)))  # nothing beside the add-on
        _JOBS["job"] = job
        _CANCEL["requested"] = False
        settings = context.scene.parcel3d
        settings.job_label, settings.job_progress, settings.job_running = self.kind, 0.0, True
        return job

    def _finish(self, context, job) -> set:
        _JOBS.pop("job", None)
        settings = context.scene.parcel3d
        settings.job_running, settings.job_progress = False, 1.0 if job.returncode == 0 else settings.job_progress
        last = job.last_line()
        if job.returncode == 0:
            self.report({"INFO"}, f"{self.kind}: done. {last}")
            return {"FINISHED"}
        self.report({"ERROR"}, f"{self.kind} stopped (exit {job.returncode}): {last} (log: {job.log})")
        return {"CANCELLED"}

    def execute(self, context):
        """Without a window (scripts, tests): run to the end, blocking."""
        job = self._start(context)
        job.process.wait()
        job.poll()
        return self._finish(context, job)

    def invoke(self, context, event):
        from .reports import begin_modal

        self._start(context)
        return begin_modal(self, context, 0.5)

    def modal(self, context, event):
        job = _JOBS.get("job")
        if job is None:
            return {"CANCELLED"}
        wm = context.window_manager
        if event.type == "ESC" or _CANCEL["requested"]:
            job.cancel()
            self._cleanup(context)
            _JOBS.pop("job", None)
            context.scene.parcel3d.job_running = False
            self.report({"WARNING"}, f"{self.kind}: cancelled; finished items are kept and the next run resumes")
            return {"CANCELLED"}
        if event.type == "TIMER":
            done, fraction = job.poll()
            context.scene.parcel3d.job_progress = fraction
            wm.progress_update(int(fraction * 1000))
            for area in context.screen.areas if context.screen else []:
                area.tag_redraw()
            if done:
                self._cleanup(context)
                return self._finish(context, job)
        return {"PASS_THROUGH"}

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
        wm.progress_end()


class PARCEL3D_OT_cancel_job(bpy.types.Operator):
    """Stop the running farm job (finished items are kept; the next run resumes)"""

    bl_idname = "parcel3d.cancel_job"
    bl_label = "Cancel Job"

    @classmethod
    def poll(cls, context):
        return "job" in _JOBS

    def execute(self, context):
        _CANCEL["requested"] = True
        return {"FINISHED"}


class PARCEL3D_OT_open_release_folder(bpy.types.Operator):
    """Open the output (release) folder in the file browser"""

    bl_idname = "parcel3d.open_release_folder"
    bl_label = "Open Release Folder"

    def execute(self, context):
        from .preferences import output_folder

        folder = output_folder(context)
        Path(folder).mkdir(parents=True, exist_ok=True)
        if bpy.app.background:  # nothing to show: say where it is
            self.report({"INFO"}, folder)
            return {"FINISHED"}
        bpy.ops.wm.path_open(filepath=folder)
        return {"FINISHED"}


CLASSES = (PARCEL3D_OT_farm_job, PARCEL3D_OT_cancel_job, PARCEL3D_OT_open_release_folder)
