"""Sample scene specs from the catalog, a scene preset and a seed (Kubric-style: pure data).

Scene ``i`` depends on (release seed, i) and the asset pools only, never on other scenes, so
any range of scenes can be planned, sharded and resumed independently.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..envmaps import sky as procedural_sky
from ..geometry import raster
from ..geometry.camera import focal_pixels, intrinsics, world_to_omni
from ..assets import splits
from ..geometry.cuboid_frame import box_frame
from ..names import scene_id
from ..io.objio import read_obj
from ..look.parcel import LOOK_STREAM, LookPools, finish_look, sample_look, tear_labels
from .resting import (SIZES, VISIBLE_HORIZONTAL, axes_by_size, choose_rest, face_name, horizontal, rest_for_impact, rest_rotation)
from ..io.rounding import MEASURE, rounded
from .camera_sampling import sample_camera
from ..config.recipe import RenderSettings, SceneSettings
from .placement import Layout, outline, place_around, place_occluder
from .spec import SPEC_VERSION, referenced_assets, with_hash

UP = np.array([0.0, 0.0, 1.0])
#: Linear luminance the background's 95th percentile may reach at the preset's strongest environment
#: strength (1.0 = white under the Standard view transform; 0.6 leaves room for a white parcel or
#: distractor lit more directly than the floor: at 0.9 a night hallway's lamp-lit mailer clipped 5.9%).
BACKGROUND_WHITE = 0.6


@dataclass(frozen=True)
class Asset:
    """A placeable mesh: a scaled variant or damaged model of a picked model, or a distractor model."""

    id: str             # registry id
    sha256: str         # registry content hash
    model: str
    mesh: str           # resolved path of the mesh (read for placement and occlusion)
    texture: str | None  # resolved path of its own texture
    box_to_file: tuple  # (4, 4) nested tuple: the OBB frame -> the mesh file's frame
    extents: tuple      # (3,) OBB edge lengths in metres
    split: str
    group: str | None = None
    variant: int | None = None
    damage: dict | None = None  # damaged models: volume ratio, impact direction (box frame), face, preset
    rest: str | None = None     # damaged models: the variant whose UV atlas the texture is painted in
    rest_mesh: str | None = None  # ... and its resolved mesh path

    @property
    def obb(self) -> np.ndarray:
        return np.asarray(self.box_to_file, float)


def _tup(m) -> tuple:
    return tuple(tuple(float(x) for x in row) for row in m)


def _from_registry(registry, asset_id: str) -> Asset:
    a = registry.get(asset_id)
    texture = str(registry.path(asset_id, "texture")) if "texture" in a["files"] else None
    rest = a.get("rest")
    return Asset(id=asset_id, sha256=a["sha256"], model=a["model"], mesh=str(registry.path(asset_id, "mesh")),
                 texture=texture, box_to_file=_tup(a["box_to_file"]), extents=tuple(a["extents"]), split=a["split"],
                 group=a.get("group"), variant=a.get("index"), damage=a.get("damage"), rest=rest,
                 rest_mesh=str(registry.path(rest, "mesh")) if rest else None)


def target_assets(registry) -> list[Asset]:
    """Every scaled variant of every picked model."""
    return [_from_registry(registry, i) for i in registry.ids("variant")]


def damaged_assets(registry) -> list[Asset]:
    """Every damaged model; its box is the original cuboid's."""
    return [_from_registry(registry, i) for i in registry.ids("damaged")]


def distractor_assets(registry) -> list[Asset]:
    """Models of class distractor (never 'removed' ones)."""
    return [_from_registry(registry, i) for i in registry.ids("model")
            if registry.get(i).get("model_class") == "distractor"]


@functools.lru_cache(maxsize=512)
def _obj(path: str):
    """A mesh file read once per process (planning samples many scenes of the same assets)."""
    return read_obj(path)


def _mesh(path: str) -> tuple[np.ndarray, np.ndarray]:
    obj = _obj(path)
    return obj.vertices, obj.faces


def _has_uvs(path: str) -> bool:
    return _obj(path).face_uvs is not None


def _obb_corners(asset: Asset, matrix: np.ndarray) -> np.ndarray:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    local = signs * np.asarray(asset.extents) / 2
    box = local @ asset.obb[:3, :3].T + asset.obb[:3, 3]
    return box @ matrix[:3, :3].T + matrix[:3, 3]


def _footprint_radius(asset: Asset, matrix: np.ndarray | None = None) -> float:
    """Radius of a vertical cylinder around the asset's box as posed by ``matrix`` (file -> world; a
    yaw does not change it), for non-interpenetration."""
    c = _obb_corners(asset, np.eye(4) if matrix is None else np.asarray(matrix, float))
    centre = (c.max(0) + c.min(0)) / 2
    return float(np.linalg.norm((c - centre)[:, :2], axis=1).max())


def place_target(asset: Asset, rotation: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """Target pose: the mesh turned by ``rotation`` (file frame -> world; default none), its box
    centred over the origin, its mesh resting on z = 0. Returns (matrix, R_world, centre, dims):
    the mesh file -> world matrix and the box in the gravity-aligned object frame."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, float)
    v = _mesh(asset.mesh)[0] @ R.T
    box_centre = R @ asset.obb[:3, 3]
    matrix = np.eye(4)
    matrix[:3, :3] = R
    matrix[:3, 3] = [-box_centre[0], -box_centre[1], -float(v[:, 2].min())]
    R_world, centre, dims = box_frame(matrix @ asset.obb, asset.extents)
    return matrix, R_world, centre, dims


def place_distractor(asset: Asset, position_xy, yaw: float) -> np.ndarray:
    """Pose of a distractor: yawed about +Z, box centre over ``position_xy``, resting on z = 0."""
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    corners = _obb_corners(asset, m)
    centre = (corners.max(0) + corners.min(0)) / 2
    m[:3, 3] = [position_xy[0] - centre[0], position_xy[1] - centre[1], -corners[:, 2].min()]
    return m


def _u(rng, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def _camera_triangles(path: str, matrix: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    v, f = _mesh(path)
    return raster.mesh_triangles_cam(v @ matrix[:3, :3].T + matrix[:3, 3], f, R, t)


class OcclusionCheck:
    """Visible fraction of the target for changing distractor layouts, by z-buffer rasterisation.

    The target's own depth image is rasterised once; each layout only rasterises the distractor
    triangles whose screen box overlaps the target's.
    """

    def __init__(self, target: tuple, cam_to_world: np.ndarray, K: np.ndarray, width: int, height: int):
        self.R, self.t = world_to_omni(cam_to_world)
        self.K, self.size = K, (width, height)
        tris = _camera_triangles(target[0], target[1], self.R, self.t)
        self.depth, ids = raster.rasterize(tris, np.ones(len(tris), int), K, width, height)
        self.silhouette = ids == 1
        ys, xs = np.nonzero(self.silhouette)
        self.box = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) if len(xs) else None
        self._depths: dict[tuple, np.ndarray | None] = {}

    def visible(self, distractors: list[tuple]) -> float:
        """``distractors``: (mesh path, (4, 4) file -> world matrix) each."""
        total = int(self.silhouette.sum())
        if not total or not distractors:
            return 1.0 if total else 0.0
        depths = [d for d in (self._depth_of(p, m) for p, m in distractors) if d is not None]
        if not depths:
            return 1.0
        # the nearest surface of several distractors is the minimum of each one's own z-buffer: the
        # same pixels as rasterising them together, and a layout growing by one rasterises only the new one
        depth = depths[0] if len(depths) == 1 else np.minimum.reduce(depths)
        hidden = self.silhouette & (depth < self.depth)
        return 1.0 - float(hidden.sum()) / total

    def _depth_of(self, path: str, matrix) -> np.ndarray | None:
        """One distractor's z-buffer over the image (None when no triangle's screen box meets the
        target's), cached by pose: layouts are re-checked as they grow."""
        key = (path, np.asarray(matrix, float).tobytes())
        if key in self._depths:
            return self._depths[key]
        v, f = _mesh(path)
        matrix = np.asarray(matrix, float)
        cam = (v @ matrix[:3, :3].T + matrix[:3, 3]) @ np.asarray(self.R, float).T + np.asarray(self.t, float)
        with np.errstate(divide="ignore", invalid="ignore"):  # vertices behind the camera: never rasterised
            uv = cam[:, :2] / cam[:, 2:3] @ np.diag([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
        x0, y0, x1, y1 = self.box
        depth = None
        # the whole mesh's screen box first (a NaN of a vertex behind the camera fails every comparison: no skip)
        if not (uv[:, 0].max() < x0 or uv[:, 0].min() > x1 or uv[:, 1].max() < y0 or uv[:, 1].min() > y1):
            tri_uv = uv[f]
            hit = (tri_uv[..., 0].max(1) >= x0) & (tri_uv[..., 0].min(1) <= x1) & (tri_uv[..., 1].max(1) >= y0) & \
                (tri_uv[..., 1].min(1) <= y1)
            if hit.any():
                depth, _ = raster.rasterize(cam[f[hit]], np.ones(int(hit.sum()), int), self.K, *self.size)
        self._depths[key] = depth
        return depth


def _rest(rng, target: Asset, preset: dict, damaged: bool) -> tuple[np.ndarray, tuple[int, float], np.ndarray | None]:
    """(file -> world rotation, (OBB axis, sign) of the face down, impact direction in the world or None)."""
    axis, sign = choose_rest(rng, target.extents, preset["target"]["resting"])
    yaw = float(rng.uniform(0.0, 360.0))
    R = rest_rotation(target.obb[:3, :3], axis, sign, yaw)
    if not damaged:
        return R, (axis, sign), None
    impact_box = np.asarray(target.damage["impact_direction_box"], float)
    d_world = R @ target.obb[:3, :3] @ impact_box
    if horizontal(d_world) < VISIBLE_HORIZONTAL:  # the dent would face up or down: roll onto a side
        axis, sign = rest_for_impact(rng, impact_box)
        R = rest_rotation(target.obb[:3, :3], axis, sign, yaw)
        d_world = R @ target.obb[:3, :3] @ impact_box
    return R, (axis, sign), d_world


def env_scale(mean: float, background: float | None, environment: dict) -> float:
    """The factor that normalises a map: its mean luminance to the preset's ``luminance`` (every map
    lights the parcel alike), but no further than keeps the background's 95th percentile below
    :data:`BACKGROUND_WHITE` at the preset's strongest ``strength`` (a sunlit pavement under a dim
    mean would blow out otherwise)."""
    scale = float(environment["luminance"]) / mean
    if background:
        scale = min(scale, BACKGROUND_WHITE / (background * float(environment["strength"][1])))
    return scale


def sample_scene(*, index: int, seed: int, split: str, targets: list[Asset], distractors: list[Asset],
                 envmaps: list[str], preset: dict, render: RenderSettings, settings: SceneSettings,
                 hashes: dict[str, str], damaged: list[Asset] = (),
                 damaged_fraction: float = 0.0, pools: LookPools | None = None,
                 env_luminance: dict | None = None) -> dict:
    """One scene spec; deterministic in (seed, index) and the pools.

    ``targets`` are the candidate intact targets for this scene (e.g. one group's variants),
    ``damaged`` the group's damaged models (used with probability ``damaged_fraction``),
    ``distractors`` the distractor models of the scene's split, ``envmaps`` the split's map ids
    (``env_luminance``: id -> (mean luminance, background p95), to normalise each map's exposure), ``pools`` the
    split's cardboard boards and decal artwork (none: the target keeps its own texture),
    ``hashes`` asset id -> content hash (the registry's); ``render`` and ``settings`` are the recipe's
    ``render`` and ``scenes`` sections.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    scene_seed = int(rng.integers(0, 2**31 - 1))
    is_damaged = bool(damaged) and rng.uniform() < damaged_fraction
    pool_t = list(damaged) if is_damaged else targets
    target = pool_t[int(rng.integers(len(pool_t)))]
    category = "damaged box" if is_damaged else "normal box"
    rotation, (rest_axis, rest_sign), d_world = _rest(rng, target, preset, is_damaged)
    t_matrix, R_world, centre, dims = place_target(target, rotation)
    box = {"R_world": rounded(R_world), "center_world": rounded(centre), "dimensions": rounded(dims)}
    t_radius = _footprint_radius(target, t_matrix)

    cam_p, occ_p, fx = preset["camera"], preset["occlusion"], preset["effects"]
    width, height = render.width, render.height
    damage, impact_az = None, None
    if is_damaged:
        visible = horizontal(d_world) > 0.3
        azimuth = float(np.degrees(np.arctan2(d_world[1], d_world[0])) % 360.0)
        impact_az = azimuth if visible else None
        damage = {**{k: v for k, v in target.damage.items() if k != "impact_direction_box"},
                  "impact_direction_world": rounded(d_world, MEASURE),
                  "impact_azimuth_deg": round(azimuth, 6), "impact_visible": bool(visible)}
    camera = sample_camera(rng, cam_p, box, width, height, impact_az, preset["truncation"])
    cam = np.asarray(camera["matrix"], float)

    pool = [d for d in distractors if splits.uses(d.split, split)]
    count = int(rng.integers(preset["distractors"]["min"], preset["distractors"]["max"] + 1)) if pool else 0
    chosen = [pool[int(i)] for i in rng.choice(len(pool), size=min(count, len(pool)), replace=False)] if count else []
    occlude = bool(chosen) and rng.uniform() < occ_p["share"]
    layout, vis, attempts = _layout(rng, chosen, occlude, target, t_matrix, centre, t_radius, cam, camera, preset,
                                    width, height, settings)

    if envmaps:
        env_id = envmaps[int(rng.integers(len(envmaps)))]
        env = {"kind": "map", "asset": env_id, "normalised_from": None}
    else:
        env = {"kind": "procedural", "sun_elevation_deg": float(rng.uniform(25, 70)),
               "sun_azimuth_deg": float(rng.uniform(0, 360))}
    strength = _u(rng, preset["environment"]["strength"])
    mean, background = (env_luminance or {}).get(env_id, (None, None)) if envmaps else (None, None)
    if mean:
        env["normalised_from"] = rounded(mean, MEASURE)
        strength *= env_scale(mean, background, preset["environment"])
    elif not envmaps:  # the studio sky's sun would blow out a white parcel at the strongest strengths
        strength *= procedural_sky.exposure_scale(env["sun_elevation_deg"], preset["environment"]["strength"][1])
    env["strength"] = rounded(strength, MEASURE)
    env["rotation_deg"] = _u(rng, preset["environment"]["rotation_deg"])

    distance = camera["distance_m"]
    f_px = focal_pixels(camera["focal_mm"], width, cam_p["sensor_mm"])
    dof = {"fstop": _u(rng, fx["fstop"]), "focus_m": float(distance)} if rng.uniform() < fx["dof_p"] else None
    motion = None
    if rng.uniform() < fx["motion_blur_p"]:
        px, ang = _u(rng, fx["motion_px"]), rng.uniform(0, 2 * np.pi)
        shift = px / f_px * distance
        motion = rounded((np.cos(ang) * cam[:3, 0] + np.sin(ang) * cam[:3, 1]) * shift)
    effects = {"floor": bool(fx["floor"]), "dof": dof, "motion": motion, "exposure": _u(rng, fx["exposure"]),
               "noise_sigma": _u(rng, fx["noise_sigma"])}

    pools = pools or LookPools()
    rest = target.rest_mesh or target.mesh
    texture, decals = sample_look(np.random.default_rng([int(seed), int(index), LOOK_STREAM]), has_uvs=_has_uvs(rest),
                                  box_to_world=t_matrix @ target.obb, extents=target.extents, pools=pools)
    marked = is_damaged and bool(target.damage.get("punctures") or target.damage.get("surface"))
    texture = finish_look(texture, damaged=is_damaged, texture=target.texture, rest=target.rest or target.id,
                          box_to_file=target.obb, extents=target.extents, pools=pools,
                          painted_damage=marked and _has_uvs(rest))
    if is_damaged:
        decals = tear_labels(decals, target.damage.get("surface", []))
        if "torn_label" in damage["types"] and not any(d["torn"] for d in decals):
            damage = {**damage, "types": [t for t in damage["types"] if t != "torn_label"]}  # no label to tear here
    spec = {
        "version": SPEC_VERSION,
        "index": int(index),
        "scene_id": scene_id(split, index),
        "split": split,
        "seed": scene_seed,
        "preset": preset.get("_name", "custom"),
        "category": category,
        "target": {"asset": target.id, "model": target.model, "variant": target.variant,
                   "matrix": rounded(t_matrix), "instance_id": 1, "damage": damage,
                   "resting": {"face": face_name(rest_axis, rest_sign),
                               "size": SIZES[axes_by_size(target.extents).index(rest_axis)]},
                   "box": box},
        "distractors": [{"asset": d.id, "model": d.model, "matrix": rounded(m), "instance_id": k + 2}
                        for k, (d, m) in enumerate(layout.placed)],
        "environment": env,
        "camera": camera,
        "effects": effects,
        "render": {"width": width, "height": height, "samples": render.samples, "seed": scene_seed % 65536,
                   "adaptive_threshold": float(render.adaptive_threshold), "denoise": render.denoise,
                   "threads": render.threads, "voxel_res": render.voxel_res, "damage_mask": render.damage_mask},
        "occlusion": {"max": float(occ_p["max"]), "precheck_visibility": round(vis, 6),
                      "precheck_attempts": attempts, "distractors_dropped": count - len(layout.placed),
                      "render_resamples": int(occ_p["render_resamples"]),
                      "occluder": None if layout.occluder is None else layout.occluder + 2,
                      "target_visibility": None if layout.target_visibility is None
                      else round(layout.target_visibility, 6)},
        "texture": texture,
        "decals": decals,
    }
    spec["assets"] = {i: hashes[i] for i in sorted(referenced_assets(spec))}
    return with_hash(spec)


def _height(asset: Asset) -> float:
    return float(np.ptp(_obb_corners(asset, np.eye(4))[:, 2]))


def _footprint(asset: Asset, matrix: np.ndarray) -> np.ndarray:
    """The asset's box outline on the ground as posed by ``matrix``."""
    return outline(_obb_corners(asset, matrix))


def _layout(rng, chosen, occlude: bool, target: Asset, t_matrix, centre, t_radius: float, cam, camera: dict,
            preset: dict, width: int, height: int, settings: SceneSettings) -> tuple[Layout, float, int]:
    """Distractor poses (never interpenetrating) whose pre-check visibility of the target is above the
    preset's limit; in an occlusion scene, one of them in front of the target. Returns (layout,
    visibility, layouts tried); distractors that could not be placed are simply absent."""
    occ_p = preset["occlusion"]
    if not chosen:
        return Layout(), 1.0, 0
    scale = float(occ_p["precheck_scale"])
    small = (max(8, int(width * scale)), max(8, int(height * scale)))
    K_small = intrinsics(camera["focal_mm"], small[0], small[1], camera["sensor_mm"])
    check = OcclusionCheck((target.mesh, t_matrix), cam, K_small, *small)
    visible = lambda placed: check.visible([(d.mesh, m) for d, m in placed])
    eye = np.asarray(cam, float)[:3, 3]
    target_outline = _footprint(target, t_matrix)
    attempts = 0
    while chosen:
        attempts += 1
        outlines = [target_outline]
        layout = Layout()
        others = chosen
        # the tallest distractors first: a tall one hides the target from a larger stretch of ground
        for k in sorted(range(len(chosen)), key=lambda k: -_height(chosen[k])) if occlude else ():
            hit = place_occluder(rng, chosen[k], centre[:2], target_outline, eye, occ_p["visibility"],
                                 place_distractor, _footprint, _footprint_radius, visible, outlines,
                                 height=_height(chosen[k]), settings=settings)
            if hit is not None:
                layout.placed.append((chosen[k], hit[0]))
                layout.occluder, layout.target_visibility = 0, hit[1]
                others = chosen[:k] + chosen[k + 1:]
                break
        layout.placed += place_around(rng, others, centre[:2], t_radius, preset["distractors"]["gap_m"],
                                      place_distractor, _footprint, _footprint_radius, outlines, settings)[0]
        vis = visible(layout.placed) if layout.placed else 1.0
        if vis >= 1.0 - occ_p["max"]:
            return layout, vis, attempts
        if attempts >= occ_p["attempts"]:  # give up on one distractor and try again
            chosen, attempts = chosen[:-1], 0
            occlude = occlude and bool(chosen)
    return Layout(), 1.0, attempts


