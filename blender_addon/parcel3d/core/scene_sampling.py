"""Sample scene specs from the catalog, a scene preset and a seed (Kubric-style: pure data).

Scene ``i`` depends on (release seed, i) and the asset pools only, never on other scenes, so
any range of scenes can be planned, sharded and resumed independently.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from . import raster
from .camera import focal_pixels, intrinsics, look_at, orbit_position, world_to_omni
from .cuboid_frame import box_frame
from .objio import read_obj
from .parcel_look import LOOK_STREAM, LookPools, finish_look, sample_look
from . import splits
from .names import scene_id
from .rounding import MEASURE, rounded
from .spec import SPEC_VERSION, referenced_assets, with_hash

UP = np.array([0.0, 0.0, 1.0])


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


def _footprint_radius(asset: Asset) -> float:
    """Radius of a vertical cylinder around the asset's box (for non-interpenetration)."""
    c = _obb_corners(asset, np.eye(4))
    centre = (c.max(0) + c.min(0)) / 2
    return float(np.linalg.norm((c - centre)[:, :2], axis=1).max())


def place_target(asset: Asset) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """Target pose: box centred over the origin, its mesh resting on z = 0. Returns (matrix, R, centre, dims)."""
    R_file, c_file, dims = box_frame(asset.obb, asset.extents)
    lowest = float(_mesh(asset.mesh)[0][:, 2].min())
    matrix = np.eye(4)
    matrix[:3, 3] = [-c_file[0], -c_file[1], -lowest]
    return matrix, R_file, c_file + matrix[:3, 3], dims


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

    def visible(self, distractors: list[tuple]) -> float:
        """``distractors``: (mesh path, (4, 4) file -> world matrix) each."""
        total = int(self.silhouette.sum())
        if not total or not distractors:
            return 1.0 if total else 0.0
        tris = np.concatenate([_camera_triangles(p, m, self.R, self.t) for p, m in distractors])
        uv = tris[..., :2] / tris[..., 2:3] @ np.diag([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
        x0, y0, x1, y1 = self.box
        hit = (uv[..., 0].max(1) >= x0) & (uv[..., 0].min(1) <= x1) & (uv[..., 1].max(1) >= y0) & \
            (uv[..., 1].min(1) <= y1)
        if not hit.any():
            return 1.0
        depth, _ = raster.rasterize(tris[hit], np.ones(int(hit.sum()), int), self.K, *self.size)
        hidden = self.silhouette & (depth < self.depth)
        return 1.0 - float(hidden.sum()) / total


def sample_scene(*, index: int, seed: int, split: str, targets: list[Asset], distractors: list[Asset],
                 envmaps: list[str], preset: dict, render: dict, hashes: dict[str, str], damaged: list[Asset] = (),
                 damaged_fraction: float = 0.0, pools: LookPools | None = None) -> dict:
    """One scene spec; deterministic in (seed, index) and the pools.

    ``targets`` are the candidate intact targets for this scene (e.g. one group's variants),
    ``damaged`` the group's damaged models (used with probability ``damaged_fraction``),
    ``distractors`` the distractor models of the scene's split, ``envmaps`` the split's map ids,
    ``pools`` the split's cardboard boards and decal artwork (none: the target keeps its own
    texture), ``hashes`` asset id -> content hash (the registry's).
    """
    rng = np.random.default_rng([int(seed), int(index)])
    scene_seed = int(rng.integers(0, 2**31 - 1))
    is_damaged = bool(damaged) and rng.uniform() < damaged_fraction
    pool_t = list(damaged) if is_damaged else targets
    target = pool_t[int(rng.integers(len(pool_t)))]
    category = "damaged box" if is_damaged else "normal box"
    t_matrix, R_file, centre, dims = place_target(target)
    R_world = t_matrix[:3, :3] @ R_file
    t_radius = _footprint_radius(target)

    cam_p, occ_p, fx = preset["camera"], preset["occlusion"], preset["effects"]
    width, height = int(render["width"]), int(render["height"])
    elevation = _u(rng, cam_p["elevation_deg"])
    azimuth = _u(rng, cam_p["azimuth_deg"]) % 360.0
    damage = None
    if is_damaged:
        # look at the dent: azimuth within +-window of the impact side's horizontal direction
        d_world = t_matrix[:3, :3] @ target.obb[:3, :3] @ np.asarray(target.damage["impact_direction_box"], float)
        window = float(cam_p["damaged_azimuth_window_deg"])
        offset = float(rng.uniform(-window, window))
        visible = bool(np.hypot(d_world[0], d_world[1]) > 0.3)
        impact_az = float(np.degrees(np.arctan2(d_world[1], d_world[0])) % 360.0)
        if visible:
            azimuth = (impact_az + offset) % 360.0
        damage = {**{k: v for k, v in target.damage.items() if k != "impact_direction_box"},
                  "impact_direction_world": rounded(d_world, MEASURE),
                  "impact_azimuth_deg": round(impact_az, 6), "impact_visible": visible}
    focal = _u(rng, cam_p["focal_mm"])
    fill = _u(rng, cam_p["fill"])
    radius = 0.5 * float(np.linalg.norm(dims))
    f_px = focal_pixels(focal, width, cam_p["sensor_mm"])
    half_fov = np.arctan(min(width, height) / 2 / f_px)
    distance = radius / np.sin(fill * half_fov)
    jitter = rng.uniform(-1, 1, 3) * cam_p["jitter"] * radius
    look = centre + jitter
    eye = orbit_position(look, elevation, azimuth, distance)
    cam = look_at(eye, look, UP)

    pool = [d for d in distractors if splits.uses(d.split, split)]
    count = int(rng.integers(preset["distractors"]["min"], preset["distractors"]["max"] + 1)) if pool else 0
    chosen = [pool[int(i)] for i in rng.choice(len(pool), size=min(count, len(pool)), replace=False)] if count else []

    def draw_layout():
        placed, mats = [], []
        for d in chosen:
            r = _footprint_radius(d)
            for _ in range(50):  # rejection sampling on the ground plane
                gap = _u(rng, preset["distractors"]["gap_m"])
                angle = rng.uniform(0, 2 * np.pi)
                dist = t_radius + r + gap + rng.uniform(0, 2 * r)
                p = centre[:2] + dist * np.array([np.cos(angle), np.sin(angle)])
                if all(np.linalg.norm(p - q) >= r + rq + 0.01 for q, rq in placed):
                    break
            placed.append((p, r))
            mats.append(place_distractor(d, p, float(rng.uniform(0, 2 * np.pi))))
        return mats

    scale = float(occ_p["precheck_scale"])
    small = (max(8, int(width * scale)), max(8, int(height * scale)))
    K_small = intrinsics(focal, small[0], small[1], cam_p["sensor_mm"])
    occlusion = OcclusionCheck((target.mesh, t_matrix), cam, K_small, *small) if chosen else None
    attempts, mats, vis = 0, [], 1.0
    while True:
        mats = draw_layout()
        attempts += 1
        vis = occlusion.visible([(d.mesh, m) for d, m in zip(chosen, mats)]) if chosen else 1.0
        if vis >= 1.0 - occ_p["max"] or not chosen:
            break
        if attempts >= occ_p["attempts"]:
            chosen, attempts = chosen[:-1], 0  # give up on one distractor, recorded below
    dropped = count - len(chosen)

    if envmaps:
        env = {"kind": "map", "asset": envmaps[int(rng.integers(len(envmaps)))]}
    else:
        env = {"kind": "procedural", "sun_elevation_deg": float(rng.uniform(25, 70)),
               "sun_azimuth_deg": float(rng.uniform(0, 360))}
    env["strength"] = _u(rng, preset["environment"]["strength"])
    env["rotation_deg"] = _u(rng, preset["environment"]["rotation_deg"])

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
    texture = finish_look(texture, damaged=is_damaged, texture=target.texture, rest=target.rest or target.id,
                          box_to_file=target.obb, extents=target.extents, pools=pools)

    r6 = rounded
    spec = {
        "version": SPEC_VERSION,
        "index": int(index),
        "scene_id": scene_id(split, index),
        "split": split,
        "seed": scene_seed,
        "preset": preset.get("_name", "custom"),
        "category": category,
        "target": {"asset": target.id, "model": target.model, "variant": target.variant,
                   "matrix": r6(t_matrix), "instance_id": 1, "damage": damage,
                   "box": {"R_world": r6(R_world), "center_world": r6(centre), "dimensions": r6(dims)}},
        "distractors": [{"asset": d.id, "model": d.model, "matrix": r6(m), "instance_id": k + 2}
                        for k, (d, m) in enumerate(zip(chosen, mats))],
        "environment": env,
        "camera": {"elevation_deg": elevation, "azimuth_deg": azimuth, "distance_m": float(distance),
                   "focal_mm": focal, "sensor_mm": float(cam_p["sensor_mm"]), "fill": fill,
                   "look_at": r6(look), "jitter_m": r6(jitter), "matrix": r6(cam)},
        "effects": effects,
        "render": {"width": width, "height": height, "samples": int(render["samples"]), "seed": scene_seed % 65536,
                   "adaptive_threshold": float(render["adaptive_threshold"]), "denoise": bool(render["denoise"]),
                   "threads": int(render["threads"]), "device": str(render["device"])},
        "occlusion": {"max": float(occ_p["max"]), "precheck_visibility": round(vis, 6),
                      "precheck_attempts": attempts, "distractors_dropped": dropped,
                      "render_resamples": int(occ_p["render_resamples"])},
        "texture": texture,
        "decals": decals,
    }
    spec["assets"] = {i: hashes[i] for i in sorted(referenced_assets(spec))}
    return with_hash(spec)
