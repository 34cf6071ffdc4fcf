"""``python -m farm view``: a Rerun recording (``.rrd``) of a release's scenes in 3D.

This is the only module that imports the Rerun SDK (``rerun-sdk``, pinned in
``requirements-view.txt``); every other command, and a release itself, works without it.

Entities (all static: a scene has no time), one subtree per scene, every position in that scene's
Omni3D camera frame (metres; x right, y down, z forward = Rerun's ``RDF``)::

    scenes/<scene_id>                    ViewCoordinates RDF, AnnotationContext (mask ids -> labels)
    scenes/<scene_id>/info               TextDocument: the scene's records in brief
    scenes/<scene_id>/camera             Pinhole: K, image size, camera_xyz RDF (at the origin)
    scenes/<scene_id>/camera/rgb         Image (rgb.png)
    scenes/<scene_id>/camera/depth       DepthImage (depth.exr, metres; 0 where no surface)
    scenes/<scene_id>/camera/mask        SegmentationImage (mask.png instance ids)
    scenes/<scene_id>/points             Points3D: the depth map back-projected, subsampled, RGB colours
    scenes/<scene_id>/objects/<ann_id>/box     Boxes3D: centre, half sizes, rotation of the 3D box
    scenes/<scene_id>/objects/<ann_id>/mesh    Mesh3D: the GT mesh (model/model.obj) in place
    scenes/<scene_id>/objects/<ann_id>/impact  Arrows3D: box centre -> impact side (damaged boxes)
"""

from __future__ import annotations

import hashlib
import os
import sys
import uuid
from pathlib import Path

import numpy as np

import rerun as rr
import rerun.blueprint as rrb

from parcel3d.core.errors import Parcel3DError

from ..progress import bar
from .scenes import SCENE_ERRORS, Scene, environment_name, impact_direction_cam, resting_face, scene_problem

APPLICATION_ID = "parcel3d"
#: Colours: the target by category (normal / damaged), distractors, the impact arrow.
CATEGORY_COLOURS = {0: (40, 200, 60), 1: (230, 50, 40)}
DISTRACTOR_COLOUR = (80, 140, 230)
IMPACT_COLOUR = (255, 200, 0)
DEFAULT_MAX_POINTS = 40_000
VIEWER_PORT = 9876  # rr.spawn's default


def entity(scene: Scene, *parts) -> str:
    return "/".join(["scenes", rr.escape_entity_path_part(scene.scene_id), *map(str, parts)])


def half_sizes(dimensions) -> np.ndarray:
    """(3,) half extents along the object frame's x, y, z for ``dimensions = [W, H, L]`` (x = L, y = H, z = W)."""
    w, h, l = (float(d) for d in dimensions)
    return np.array([l, h, w]) / 2.0


def quaternion_xyzw(R) -> np.ndarray:
    """(4,) unit quaternion [x, y, z, w] (Rerun's order) of a rotation matrix (object -> camera)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, float)).as_quat()


def back_project(depth: np.ndarray, K: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels on a regular grid (at most ``max_points``) with a finite depth, back-projected:
    ((n, 3) camera points, (n,) rows, (n,) columns). Pixel (i, j) has its centre at (i + 0.5, j + 0.5)."""
    h, w = depth.shape
    step = max(1, int(np.ceil(np.sqrt(h * w / max(1, max_points)))))
    rows, cols = np.mgrid[step // 2:h:step, step // 2:w:step]
    rows, cols = rows.ravel(), cols.ravel()
    z = depth[rows, cols].astype(float)
    ok = np.isfinite(z) & (z > 0)
    rows, cols, z = rows[ok], cols[ok], z[ok]
    x = (cols + 0.5 - K[0, 2]) * z / K[0, 0]
    y = (rows + 0.5 - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1), rows, cols


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) area-weighted unit vertex normals (zero for unused vertices)."""
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def annotation_context(scene: Scene) -> rr.AnnotationContext:
    """Mask id -> label and colour, from the image's ``mask_instances`` (0 is the background)."""
    categories = {o.id: o for o in scene.sample.objects}
    infos = [rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0, 0))]  # transparent over the image
    for inst in sorted(scene.sample.instances, key=lambda m: m["instance_id"]):
        obj = categories.get(inst.get("annotation_id"))
        if inst.get("kind") == "target":
            name = obj.category_name if obj is not None else "target"
            colour = CATEGORY_COLOURS.get(obj.category_id if obj is not None else 0, CATEGORY_COLOURS[0])
            label = f"target: {name} ({inst.get('model')})"
        else:
            colour, label = DISTRACTOR_COLOUR, f"distractor: {inst.get('model')}"
        infos.append(rr.AnnotationInfo(id=int(inst["instance_id"]), label=label, color=colour))
    return rr.AnnotationContext(infos)


def info_text(scene: Scene, spec: dict | None) -> str:
    s = scene.sample
    lines = [f"# {scene.scene_id}", "", f"- split: {scene.split}, image id {s.image_id}, {s.size[0]}x{s.size[1]} px",
             f"- image: `{s.file}`", f"- environment: {environment_name(spec)}", f"- resting face: {resting_face(spec)}"]
    for obj in s.objects:
        r = obj.record
        lines.append(f"- annotation {obj.id}: **{obj.category_name}** ({r.get('source_model')}), "
                     f"dimensions W H L = {', '.join(f'{d:.3f}' for d in obj.dimensions)} m, "
                     f"visibility {r.get('visibility'):.2f}, truncation {r.get('truncation'):.2f}")
        if r.get("damage"):
            d = r["damage"]
            lines.append(f"  - damage: impact face {d.get('impact_face')} "
                         f"({'visible' if d.get('impact_visible') else 'not facing the camera'}), "
                         f"volume ratio {d.get('volume_ratio'):.3f}, preset {d.get('preset')}")
    for inst in s.instances:
        lines.append(f"- mask id {inst['instance_id']}: {inst['kind']} {inst['model']}")
    return "\n".join(lines) + "\n"


def load_scene(scene: Scene, max_points: int = DEFAULT_MAX_POINTS) -> list[tuple[str, list]]:
    """Every entity of one scene (see the module's docstring) as (entity path, archetypes), all files
    read and every archetype built first: a scene with a missing or unreadable file fails here, before
    anything of it is logged."""
    s = scene.sample
    spec = scene.spec()
    K = s.K
    width, height = s.size
    rgb = s.image()
    depth = s.depth()
    ids = s.instance_ids()
    items = [(entity(scene), [rr.ViewCoordinates.RDF, annotation_context(scene)]),
             (entity(scene, "info"), [rr.TextDocument(info_text(scene, spec), media_type=rr.MediaType.MARKDOWN)]),
             (entity(scene, "camera"), [rr.Pinhole(image_from_camera=K, resolution=[width, height],
                                                   camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1)]),
             (entity(scene, "camera", "rgb"), [rr.Image(rgb)]),
             (entity(scene, "camera", "depth"),
              [rr.DepthImage(np.where(np.isfinite(depth), depth, 0.0).astype(np.float32), meter=1.0)]),
             (entity(scene, "camera", "mask"),
              [rr.SegmentationImage(ids.astype(np.uint16 if ids.max(initial=0) > 255 else np.uint8), opacity=0.5)])]
    points, rows, cols = back_project(depth, K, max_points)
    items.append((entity(scene, "points"), [rr.Points3D(points, colors=rgb[rows, cols], class_ids=ids[rows, cols],
                                                        radii=rr.Radius.ui_points(1.5))]))
    target_instance = {m.get("annotation_id"): m["instance_id"] for m in s.instances if m.get("annotation_id")}
    for obj in s.objects:
        colour = CATEGORY_COLOURS.get(obj.category_id, CATEGORY_COLOURS[0])
        items.append((entity(scene, "objects", obj.id, "box"),
                      [rr.Boxes3D(centers=[obj.center_cam], half_sizes=[half_sizes(obj.dimensions)],
                                  quaternions=[quaternion_xyzw(obj.R_cam)], colors=[colour],
                                  labels=[f"{obj.category_name} {obj.id}"])]))
        vertices, faces = obj.mesh()
        items.append((entity(scene, "objects", obj.id, "mesh"),
                      [rr.Mesh3D(vertex_positions=vertices, triangle_indices=faces,
                                 vertex_normals=vertex_normals(vertices, faces), albedo_factor=colour,
                                 class_ids=[target_instance.get(obj.id, 1)])]))
        direction = impact_direction_cam(obj.record, spec)
        if direction is not None:
            damage = obj.record["damage"]
            items.append((entity(scene, "objects", obj.id, "impact"),
                          [rr.Arrows3D(origins=[obj.center_cam], vectors=[direction * float(np.max(obj.dimensions))],
                                       colors=[IMPACT_COLOUR],
                                       labels=[f"impact {damage.get('impact_face')}"
                                               f"{'' if damage.get('impact_visible') else ' (not facing the camera)'}"])]))
    return items


def log_scene(rec: rr.RecordingStream, scene: Scene, max_points: int = DEFAULT_MAX_POINTS) -> None:
    """Every entity of one scene (see the module's docstring), static."""
    for path, archetypes in load_scene(scene, max_points):
        rec.log(path, *archetypes, static=True)


def blueprint(scenes: list[Scene]) -> rrb.Blueprint:
    """One tab per scene: the 3D scene beside the camera's image (mask over RGB), its depth and its info."""
    tabs = []
    for scene in scenes:
        root = entity(scene)
        # the boxes and impact arrows projected onto the image (not the meshes: they would hide the parcel)
        overlays = [f"{root}/objects/{o.id}/{part}" for o in scene.sample.objects for part in ("box", "impact")]
        tabs.append(rrb.Horizontal(
            # the depth image would also be drawn as a point cloud in 3D, coloured by depth: the RGB
            # points stand for it there
            rrb.Spatial3DView(name=f"{scene.scene_id} 3D", origin=root,
                              contents=[f"{root}/**", f"- {root}/camera/depth"]),
            rrb.Vertical(
                rrb.Spatial2DView(name="image + mask", origin=f"{root}/camera",
                                  contents=[f"{root}/camera/rgb", f"{root}/camera/mask"] + overlays),
                rrb.Spatial2DView(name="depth (m)", origin=f"{root}/camera", contents=[f"{root}/camera/depth"]),
                rrb.TextDocumentView(name="info", origin=f"{root}/info"),
                row_shares=[3, 3, 2]),
            column_shares=[3, 2], name=scene.scene_id))
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=False)


def viewer_executable() -> str | None:
    """The ``rerun`` viewer installed with this SDK (beside this interpreter: a venv's ``bin/``, on PATH or
    not), else None (``rr.spawn`` then searches PATH)."""
    import shutil
    import sys

    beside = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return str(beside) if beside.is_file() else shutil.which("rerun")


def recording_id(scenes: list[Scene]) -> str:
    """A recording id fixed by the release's name and the chosen scenes (the same view, the same id)."""
    key = "\n".join([scenes[0].sample.release.resolve().name if scenes else ""] +
                    [f"{s.split}/{s.scene_id}" for s in scenes])
    return str(uuid.UUID(hashlib.sha256(key.encode()).hexdigest()[:32]))


class ViewerError(Parcel3DError):
    """The viewer asked for with ``--spawn`` did not start or did not take the data."""


class NothingRecorded(Parcel3DError):
    """None of the chosen scenes could be recorded."""


def _warn(text: str) -> None:
    print(f"view: warning: {text}", file=sys.stderr, flush=True)


def _record(rec: rr.RecordingStream, scenes: list[Scene], max_points: int, desc: str) -> tuple[list[Scene], list[str]]:
    """Log each scene that can be read: (recorded scenes, one line per skipped scene, also printed)."""
    recorded, skipped = [], []
    with bar(len(scenes), desc, unit="scene") as progress:
        for scene in scenes:
            try:
                items = load_scene(scene, max_points)
            except SCENE_ERRORS as exc:
                line = f"{scene_problem(exc, scene)}; scene {scene.scene_id} skipped"
                _warn(line)
                skipped.append(line)
            else:
                for path, archetypes in items:
                    rec.log(path, *archetypes, static=True)
                recorded.append(scene)
            progress.update(1)
    return recorded, skipped


def write_view(scenes: list[Scene], out: Path, spawn: bool = False,
               max_points: int = DEFAULT_MAX_POINTS) -> tuple[Path, list[Scene], list[str]]:
    """Log ``scenes`` into ``out`` (an ``.rrd``, written to a new temporary file beside it then moved into
    place; removed on any failure, an earlier ``out`` is then left as it was); with ``spawn`` then also
    start a Rerun viewer (``rr.spawn``) and stream the same scenes to it. A scene that cannot be read
    is skipped with one warning line; NothingRecorded (and nothing written) when none could be.
    Returns (out, the recorded scenes, one line per skipped scene)."""
    import secrets

    from parcel3d.core.io.atomic import WriteError, clear_stale_temps, temp_suffix

    out = Path(out)
    # a new file of its own (O_EXCL: never a FIFO, link or file that was there), beside ``out``; one
    # left by a killed run of this host is removed first
    prefix = f".{out.name}.partial-"
    partial = out.with_name(f"{prefix}{temp_suffix()}.{secrets.token_hex(4)}")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        clear_stale_temps(out.parent, prefix)
        os.close(os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as exc:
        raise WriteError(exc.filename or partial, f"cannot write the recording: {exc.strerror or exc}") from None
    rid = recording_id(scenes)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid, send_properties=False)
    try:
        try:
            rec.set_sinks(rr.FileSink(partial))
            recorded, skipped = _record(rec, scenes, max_points, "view")
            if recorded:
                rec.send_blueprint(blueprint(recorded), make_active=False, make_default=True)
            rec.flush()
        finally:
            rec.disconnect()
        if not recorded:
            raise NothingRecorded(out, f"not written: none of the {len(scenes)} chosen scene(s) could be recorded "
                                       "(see the warnings above)")
        try:
            os.replace(partial, out)
        except OSError as exc:
            raise WriteError(out, f"cannot write the recording: {exc.strerror or exc}") from None
    except BaseException as exc:
        partial.unlink(missing_ok=True)
        if isinstance(exc, Exception) and not isinstance(exc, (Parcel3DError, OSError)):  # from the SDK
            why = " ".join(str(exc).split()) or type(exc).__name__
            raise WriteError(out, f"not written: Rerun failed ({type(exc).__name__}: {why[:300]})") from None
        raise
    if spawn:
        live = rr.RecordingStream(APPLICATION_ID, recording_id=rid, send_properties=False)
        try:
            rr.spawn(port=VIEWER_PORT, connect=False, executable_path=viewer_executable(), recording=live)
            live.set_sinks(rr.GrpcSink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/relay"),
                           default_blueprint=blueprint(recorded))
            try:
                _record(live, recorded, max_points, "viewer")
                live.flush()
            finally:
                live.disconnect()
        except RuntimeError as exc:
            raise ViewerError(out, f"--spawn: the Rerun viewer did not start or take the data (no display?); "
                                   f"the recording is written, open it with 'rerun {out}' ({exc})") from None
    return out, recorded, skipped
