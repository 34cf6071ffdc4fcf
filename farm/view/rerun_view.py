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
import uuid
from pathlib import Path

import numpy as np

import rerun as rr
import rerun.blueprint as rrb

from parcel3d.core.errors import Parcel3DError

from ..progress import bar
from .scenes import Scene, environment_name, impact_direction_cam, resting_face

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


def log_scene(rec: rr.RecordingStream, scene: Scene, max_points: int = DEFAULT_MAX_POINTS) -> None:
    """Every entity of one scene (see the module's docstring), static."""
    s = scene.sample
    spec = scene.spec()
    K = s.K
    width, height = s.size
    rec.log(entity(scene), rr.ViewCoordinates.RDF, annotation_context(scene), static=True)
    rec.log(entity(scene, "info"), rr.TextDocument(info_text(scene, spec), media_type=rr.MediaType.MARKDOWN),
            static=True)
    rec.log(entity(scene, "camera"), rr.Pinhole(image_from_camera=K, resolution=[width, height],
                                                camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1),
            static=True)
    rgb = s.image()
    rec.log(entity(scene, "camera", "rgb"), rr.Image(rgb), static=True)
    depth = s.depth()
    rec.log(entity(scene, "camera", "depth"),
            rr.DepthImage(np.where(np.isfinite(depth), depth, 0.0).astype(np.float32), meter=1.0), static=True)
    ids = s.instance_ids()
    rec.log(entity(scene, "camera", "mask"),
            rr.SegmentationImage(ids.astype(np.uint16 if ids.max(initial=0) > 255 else np.uint8), opacity=0.5),
            static=True)
    points, rows, cols = back_project(depth, K, max_points)
    rec.log(entity(scene, "points"), rr.Points3D(points, colors=rgb[rows, cols], class_ids=ids[rows, cols],
                                                 radii=rr.Radius.ui_points(1.5)), static=True)
    target_instance = {m.get("annotation_id"): m["instance_id"] for m in s.instances if m.get("annotation_id")}
    for obj in s.objects:
        colour = CATEGORY_COLOURS.get(obj.category_id, CATEGORY_COLOURS[0])
        rec.log(entity(scene, "objects", obj.id, "box"),
                rr.Boxes3D(centers=[obj.center_cam], half_sizes=[half_sizes(obj.dimensions)],
                           quaternions=[quaternion_xyzw(obj.R_cam)], colors=[colour],
                           labels=[f"{obj.category_name} {obj.id}"]), static=True)
        vertices, faces = obj.mesh()
        rec.log(entity(scene, "objects", obj.id, "mesh"),
                rr.Mesh3D(vertex_positions=vertices, triangle_indices=faces,
                          vertex_normals=vertex_normals(vertices, faces), albedo_factor=colour,
                          class_ids=[target_instance.get(obj.id, 1)]), static=True)
        direction = impact_direction_cam(obj.record, spec)
        if direction is not None:
            damage = obj.record["damage"]
            rec.log(entity(scene, "objects", obj.id, "impact"),
                    rr.Arrows3D(origins=[obj.center_cam], vectors=[direction * float(np.max(obj.dimensions))],
                                colors=[IMPACT_COLOUR],
                                labels=[f"impact {damage.get('impact_face')}"
                                        f"{'' if damage.get('impact_visible') else ' (not facing the camera)'}"]),
                    static=True)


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


def _record(rec: rr.RecordingStream, scenes: list[Scene], max_points: int, desc: str) -> None:
    try:
        with bar(len(scenes), desc, unit="scene") as progress:
            for scene in scenes:
                log_scene(rec, scene, max_points)
                progress.update(1)
        rec.flush()
    finally:
        rec.disconnect()


def write_view(scenes: list[Scene], out: Path, spawn: bool = False, max_points: int = DEFAULT_MAX_POINTS) -> Path:
    """Log ``scenes`` into ``out`` (an ``.rrd``, written to a temporary name then moved into place);
    with ``spawn`` then also start a Rerun viewer (``rr.spawn``) and stream the same scenes to it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    rid, bp = recording_id(scenes), blueprint(scenes)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid, send_properties=False)
    rec.set_sinks(rr.FileSink(partial), default_blueprint=bp)
    _record(rec, scenes, max_points, "view")
    os.replace(partial, out)
    if spawn:
        live = rr.RecordingStream(APPLICATION_ID, recording_id=rid, send_properties=False)
        try:
            rr.spawn(port=VIEWER_PORT, connect=False, executable_path=viewer_executable(), recording=live)
            live.set_sinks(rr.GrpcSink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/relay"), default_blueprint=bp)
            _record(live, scenes, max_points, "viewer")
        except RuntimeError as exc:
            raise ViewerError(out, f"--spawn: the Rerun viewer did not start or take the data (no display?); "
                                   f"the recording is written, open it with 'rerun {out}' ({exc})") from None
    return out
