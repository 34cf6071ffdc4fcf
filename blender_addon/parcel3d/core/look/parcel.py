"""A target parcel's look for one scene: cardboard or its own texture, and its decals (pure data).

Drawn from its own random stream (scene seed, index, ``LOOK_STREAM``), so adding or changing
decal pools never moves the camera or the layout of a scene. The spec records every choice;
:func:`compose` turns that record into texture pixels, identically in the farm and the GUI.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..config.recipe import DecalSettings, TextureSettings
from .decals import Placement, decal_counts, place
from ..errors import Parcel3DError
from ..io.rounding import rounded
from ..io.objio import read_obj
from .surface_texture import FACES, Decal, face_coordinates, face_extents, paint

LOOK_STREAM = 5
#: Physical decal widths (m): a 4x6" shipping label, handling stickers, printed logos.
WIDTH_M = {"shipping": (0.09, 0.13), "fragile": (0.06, 0.12), "logo": (0.05, 0.2)}
@dataclass
class LookPools:
    """What a look is drawn from: one split's baked boards and decal artwork, with the recipe's odds.

    Empty pools (the default) leave a target its own texture and no decals."""

    textures: list[dict] = field(default_factory=list)        # {"id", "tile_m"} per baked board
    decals: dict = field(default_factory=dict)                # kind -> [{"id", "aspect"}]
    cardboard_p: float = 0.0
    counts: dict = field(default_factory=dict)                # kwargs of decals.decal_counts
    size: int = TextureSettings().composite_size              # texture size without an original
    max_face_fraction: float = DecalSettings().max_face_fraction  # of a face's shorter side, per decal


def pools_from_registry(registry, split: str, textures: TextureSettings, decals: DecalSettings) -> LookPools:
    """The boards and artwork of ``split`` (or shared), with the recipe's ``textures``/``decals`` odds."""
    boards = [{"id": i, "tile_m": float(registry.get(i)["tile_m"])} for i in registry.ids("board", split)]
    art: dict = {}
    for i in registry.ids("label", split):
        a = registry.get(i)
        art.setdefault(a["label_kind"], []).append({"id": i, "aspect": float(a["aspect"])})
    counts = {"logos": tuple(decals.logos), "shipping_p": decals.shipping_p,
              "fragile": tuple(decals.fragile), "fragile_p": decals.fragile_p}
    return LookPools(textures=boards, decals=art, cardboard_p=textures.cardboard_p, counts=counts,
                     size=textures.composite_size, max_face_fraction=decals.max_face_fraction)


@functools.lru_cache(maxsize=512)
def image_size(path: str) -> tuple[int, int]:
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def bottom_face(box_to_world: np.ndarray) -> str:
    """The box face whose outward normal points most downwards in the world."""
    z = {name: sign * box_to_world[2, axis] for name, (axis, sign) in FACES.items()}
    return min(sorted(z), key=lambda n: z[n])


def upright_angle_deg(box_to_world: np.ndarray, face: str) -> float:
    """The decal rotation that puts its top towards world up on ``face`` (0 on faces facing up or down).

    A decal's top is its local +v; turned by theta, +v points along (-sin theta, cos theta).
    """
    up = np.asarray(box_to_world, float)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    up_face = face_coordinates(up[None, :], face)[0]
    if np.linalg.norm(up_face) < 0.5:  # a face looking (mostly) up or down: no "up" on it
        return 0.0
    return float(np.degrees(np.arctan2(-up_face[0], up_face[1])))


def _overlaps(a: Placement, placed: list[Placement]) -> bool:
    r = lambda p: 0.5 * float(np.hypot(*p.size))
    return any(np.hypot(*(np.subtract(a.centre, b.centre))) < 0.8 * (r(a) + r(b)) for b in placed)


def sample_look(rng: np.random.Generator, *, has_uvs: bool, box_to_world, extents, pools: LookPools
                ) -> tuple[dict, list[dict]]:
    """(spec ``texture``, spec ``decals``) for one target parcel."""
    if not has_uvs:  # nothing to paint on: the model keeps its look
        return {"kind": "original", "compose": False}, []
    board = None
    if pools.textures and rng.uniform() < pools.cardboard_p:
        board = pools.textures[int(rng.integers(len(pools.textures)))]
    counts = decal_counts(rng, **pools.counts) if pools.counts else {}
    bottom = bottom_face(np.asarray(box_to_world, float))
    faces = [f for f in FACES if f != bottom]
    areas = np.array([np.prod(face_extents(extents, f)) for f in faces])
    decals, placed = [], {f: [] for f in faces}
    for kind in ("shipping", "fragile", "logo"):
        art = pools.decals.get(kind, [])
        for _ in range(counts.get(kind, 0) if art else 0):
            artwork = art[int(rng.integers(len(art)))]
            for _attempt in range(6):
                face = faces[int(rng.choice(len(faces), p=areas / areas.sum()))]
                fw, fh = face_extents(extents, face)
                short = min(fw, fh)
                lo, hi = (min(w / short, pools.max_face_fraction) for w in WIDTH_M[kind])
                rect = np.array([[-fw / 2, -fh / 2], [fw / 2, -fh / 2], [fw / 2, fh / 2], [-fw / 2, fh / 2]])
                p = place(rng, rect, artwork["aspect"], scale_range=(min(lo, hi) * 0.9, hi), tries=40,
                          base_angle_deg=upright_angle_deg(box_to_world, face))
                if p is not None and not _overlaps(p, placed[face]):
                    placed[face].append(p)
                    decals.append({"kind": kind, "artwork": artwork["id"], "face": face,
                                   "centre": [round(c, 6) for c in p.centre],
                                   "size": [round(s, 6) for s in p.size], "angle_deg": round(p.angle_deg, 4),
                                   "torn": None})
                    break
    compose = board is not None or bool(decals)
    look = {"kind": "cardboard" if board else "original", "compose": compose}
    if board:
        look["cardboard"] = {"asset": board["id"], "tile_m": board["tile_m"]}
    return look, decals


#: The labels a torn-label mark tears (logos are printed on the board, not stuck on).
TEARABLE = ("shipping", "fragile")


def tear_labels(decals: list[dict], marks: list[dict]) -> list[dict]:
    """The scene's decals with a corner torn off each shipping and handling label, when the damaged
    model carries a ``torn_label`` mark (:mod:`parcel3d.core.damage.surface`); which corner, from the
    mark's seed and the label's index, so other draws of the scene do not move."""
    mark = next((m for m in marks if m["kind"] == "torn_label"), None)
    if mark is None:
        return decals
    out = []
    for i, d in enumerate(decals):
        if d["kind"] in TEARABLE:
            rng = np.random.default_rng([int(mark["seed"]), i])
            d = {**d, "torn": {"corner": int(rng.integers(4)),
                               "fraction": round(float(rng.uniform(*mark["fraction"])), 6),
                               "seed": int(rng.integers(2 ** 31))}}
        out.append(d)
    return out


def finish_look(look: dict, *, damaged: bool, texture: str | None, rest: str, box_to_file, extents,
                pools: LookPools, painted_damage: bool = False) -> dict:
    """Complete the texture record: the rest surface painted on (asset ``rest``), its box, the size
    (that of the model's own ``texture`` file, if any).

    A damaged parcel is always painted when it has a texture (which must be filled beyond the UV
    islands) or ``painted_damage`` (punctures, whose insides are painted dark; water stains, scuffs).
    """
    if not (look["compose"] or (damaged and (texture or painted_damage))):
        return look
    size = list(image_size(texture)) if texture else [pools.size, pools.size]
    return {**look, "compose": True, "uv_mesh": rest, "box_to_file": rounded(box_to_file), "extents": rounded(extents),
            "size": size}


def read_rgba(path: str) -> np.ndarray:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGBA"), dtype=np.float64) / 255.0
    except (OSError, ValueError) as exc:
        raise Parcel3DError(path, f"cannot read image: {exc}") from None


def compose(spec: dict, files) -> np.ndarray:
    """(h, w, 3) uint8 texture of the spec's target (``texture.compose`` must be true), top row first.

    ``files``: the spec's resolved files (:func:`spec_files.resolve`).
    """
    look = spec["texture"]
    rest = read_obj(files.uv_mesh)
    if rest.face_uvs is None:
        raise Parcel3DError(files.uv_mesh, "has no UVs to paint a texture on")
    base = read_rgba(files.target_texture)[..., :3] if files.target_texture and look["kind"] == "original" else None
    board = read_rgba(files.board)[..., :3] if look["kind"] == "cardboard" else None
    decals = [Decal(face=d["face"], placement=Placement(tuple(d["centre"]), tuple(d["size"]), d["angle_deg"]),
                    image=read_rgba(path), torn=d["torn"]) for d, path in zip(spec["decals"], files.decals)]
    texture, _ = paint(rest.vertices, rest.faces, rest.uvs, rest.face_uvs, np.asarray(look["box_to_file"], float),
                       look["extents"], tuple(look["size"]), base=base, cardboard=board,
                       tile_m=look.get("cardboard", {}).get("tile_m", 0.6), decals=decals,
                       holes=(spec["target"]["damage"] or {}).get("punctures", []),
                       marks=(spec["target"]["damage"] or {}).get("surface", []))
    return np.rint(texture * 255).astype(np.uint8)
