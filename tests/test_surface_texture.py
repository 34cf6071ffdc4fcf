"""Painting a parcel's texture in UV space, checked against an independent UV <-> surface mapping."""

import math

import numpy as np
import pytest

from parcel3d.core.look.decals import Placement
from parcel3d.core.errors import ConfigError
from parcel3d.core.look.parcel import LookPools, bottom_face, sample_look
from parcel3d.core.scenes.spec import validate_spec
from parcel3d.core.look.surface_texture import Decal, face_extents, paint, rasterize_uv
from parcel3d.core.look.texture_fill import fill_outside

EXTENTS = np.array([0.4, 0.3, 0.2])
SIZE = 256


def _face_point(face: str, u: float, v: float) -> np.ndarray:
    """The test's own definition of each face's (u, v) frame (u x v = outward normal)."""
    ex, ey, ez = EXTENTS / 2
    return {"+x": (ex, u, v), "-x": (-ex, -u, v), "+y": (-u, ey, v), "-y": (u, -ey, v),
            "+z": (u, v, ez), "-z": (u, -v, -ez)}[face]


def _island_maps():
    """Each face's UV island: uv = origin + A @ (u, v), islands rotated and mirrored on purpose."""
    maps, k = {}, 0
    for face in ("+x", "-x", "+y", "-y", "+z", "-z"):
        col, row = k % 3, k // 3
        angle = math.radians(90 * k)
        A = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]) * 0.8
        if k == 3:
            A = A @ np.diag([-1.0, 1.0])  # a mirrored island
        maps[face] = (np.array([col / 3 + 1 / 6, row / 2 + 1 / 4]), A)
        k += 1
    return maps


def _box_mesh():
    maps = _island_maps()
    verts, uvs, faces = [], [], []
    for face, (origin, A) in maps.items():
        w, h = face_extents(EXTENTS, face)
        corners = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
        base = len(verts)
        for u, v in corners:
            verts.append(_face_point(face, u, v))
            uvs.append(origin + A @ np.array([u, v]))
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(verts, float), np.array(faces), np.array(uvs, float), maps


def test_rasterized_barycentrics_reproduce_each_texel_centre():
    verts, faces, uvs, _ = _box_mesh()
    tri, bary = rasterize_uv(uvs, faces, (SIZE, SIZE))
    ys, xs = np.nonzero(tri >= 0)
    uv = np.einsum("nk,nkd->nd", bary[ys, xs], uvs[faces[tri[ys, xs]]])
    assert np.allclose(uv[:, 0] * SIZE, xs + 0.5, atol=1e-9)
    assert np.allclose((1 - uv[:, 1]) * SIZE, ys + 0.5, atol=1e-9)
    assert 0.2 < (tri >= 0).mean() < 0.9


def test_decal_lands_exactly_where_an_independent_mapping_puts_it():
    verts, faces, uvs, maps = _box_mesh()
    red = np.zeros((8, 12, 4))
    red[..., 0] = red[..., 3] = 1.0
    placement = Placement(centre=(0.04, -0.01), size=(0.12, 0.08), angle_deg=20.0)
    texture, covered = paint(verts, faces, uvs, faces, np.eye(4), EXTENTS, (SIZE, SIZE),
                             decals=[Decal("+y", placement, red)])
    # independent: texel centre -> island's inverse affine map -> face (u, v) -> inside the rotated rectangle?
    origin, A = maps["+y"]
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    uv = np.stack([(xs + 0.5) / SIZE, 1 - (ys + 0.5) / SIZE], axis=-1).reshape(-1, 2)
    face_uv = (uv - origin) @ np.linalg.inv(A).T
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    rel = face_uv - placement.centre
    local = np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c], axis=1)
    margin = 1.5 / SIZE / 0.8  # 1.5 texels, in metres on the face
    half = np.array(placement.size) / 2
    inside = (np.abs(local) < half - margin).all(1).reshape(SIZE, SIZE)
    outside = (np.abs(local) > half + margin).any(1).reshape(SIZE, SIZE)
    red_texel = (texture[..., 0] > 0.99) & (texture[..., 1] < 0.01)
    assert inside.sum() > 200
    assert red_texel[inside].all()
    assert not red_texel[outside & covered].any()  # nowhere else, on no other face


def test_cardboard_is_sampled_at_the_surface_position_so_faces_join_without_a_seam():
    verts, faces, uvs, _ = _box_mesh()
    yy, xx = np.mgrid[0:128, 0:128]
    board = np.stack([xx / 127, yy / 127, np.full_like(xx, 0.5, dtype=float)], axis=-1)  # a smooth ramp
    texture, covered = paint(verts, faces, uvs, faces, np.eye(4), EXTENTS, (SIZE, SIZE), cardboard=board,
                             tile_m=0.5)
    assert covered.any()
    # inside every island, neighbouring texels differ only as much as the smooth ramp allows
    inner = covered & np.roll(covered, 1, 1) & np.roll(covered, -1, 1)
    step = np.abs(texture - np.roll(texture, 1, 1))[inner].max()
    assert step < 0.05
    assert (texture[covered][:, 2] == pytest.approx(0.5, abs=1e-9))


def test_fill_leaves_no_unfilled_texel_and_keeps_the_islands():
    verts, faces, uvs, _ = _box_mesh()
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    image = np.stack([xx / SIZE, yy / SIZE, np.zeros_like(xx, dtype=float)], axis=-1)
    _, covered = paint(verts, faces, uvs, faces, np.eye(4), EXTENTS, (SIZE, SIZE), fill=False)
    dark = image.copy()
    dark[~covered] = 0.0
    filled = fill_outside(dark, covered)
    assert np.isfinite(filled).all()
    assert (filled[covered] == dark[covered]).all()
    assert (filled[~covered].sum(-1) > 0).all()  # the ramp is > 0 everywhere but one corner texel
    # at every mip level (box filter), no texel is much darker than the true image: no black seam
    for level in (2, 4, 8):
        small = filled.reshape(SIZE // level, level, SIZE // level, level, 3).mean((1, 3))
        truth = image.reshape(SIZE // level, level, SIZE // level, level, 3).mean((1, 3))
        assert np.abs(small - truth)[..., :2].max() < 0.2 + 2 * level / SIZE


def test_sampled_decals_fit_their_face_and_avoid_the_bottom():
    rng = np.random.default_rng(3)
    art = {k: [{"id": f"label:{k}/000", "aspect": a}] for k, a in (("shipping", 2 / 3), ("fragile", 1.5),
                                                                      ("logo", 2.0))}
    pools = LookPools(decals=art, counts={"logos": (0, 3), "shipping_p": 0.6, "fragile": (0, 2), "fragile_p": 0.4})
    total = 0
    for _ in range(300):
        extents = rng.uniform(0.12, 0.8, 3)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        box = np.eye(4)
        box[:3, :3] = R
        look, decals = sample_look(rng, has_uvs=True, box_to_world=box, extents=extents, pools=pools)
        bottom = bottom_face(box)
        for d in decals:
            total += 1
            assert d["face"] != bottom
            w, h = face_extents(extents, d["face"])
            corners = Placement(tuple(d["centre"]), tuple(d["size"]), d["angle_deg"]).corners()
            assert (np.abs(corners) <= np.array([w, h]) / 2 + 1e-9).all()
        assert look["compose"] == bool(decals)
    assert total > 300


def test_spec_rejects_a_decal_on_no_face(specs):
    import copy

    from conftest import rehash

    spec = copy.deepcopy(specs[0])
    spec["texture"] = {"kind": "original", "compose": True, "uv_mesh": spec["target"]["asset"],
                       "box_to_file": np.eye(4).tolist(), "extents": [1, 1, 1], "size": [8, 8]}
    spec["decals"] = [{"kind": "logo", "artwork": "label:logo/000", "face": "top", "centre": [0, 0], "size": [1, 1],
                       "angle_deg": 0, "torn": None}]
    spec["assets"]["label:logo/000"] = "0" * 64
    with pytest.raises(ConfigError, match="decals\\[0\\].face"):
        validate_spec(rehash(spec), "s.jsonl:1")
    spec["decals"][0]["face"] = "+z"
    validate_spec(rehash(spec), "s.jsonl:1")
    spec["texture"]["kind"] = "plastic"
    with pytest.raises(ConfigError, match="texture.kind"):
        validate_spec(rehash(spec), "s.jsonl:1")


def test_decals_on_side_faces_stand_upright_within_their_tilt():
    # each face's (u, v) axes as box-frame vectors, from this file's own face definition
    axes = {f: (np.array(_face_point(f, 1, 0)) - _face_point(f, 0, 0), np.array(_face_point(f, 0, 1)) -
                _face_point(f, 0, 0)) for f in ("+x", "-x", "+y", "-y", "+z", "-z")}
    rng = np.random.default_rng(8)
    art = {"shipping": [{"id": "label:shipping/000", "aspect": 2 / 3}], "logo": [{"id": "label:logo/000", "aspect": 2.0}]}
    pools = LookPools(decals=art, counts={"logos": (2, 3), "shipping_p": 1.0, "fragile": (0, 0), "fragile_p": 0.0})
    checked = 0
    for _ in range(200):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        box = np.eye(4)
        box[:3, :3] = R
        _, decals = sample_look(rng, has_uvs=True, box_to_world=box, extents=rng.uniform(0.2, 0.6, 3), pools=pools)
        for d in decals:
            u, v = axes[d["face"]]
            normal = R @ np.cross(u, v)
            if abs(normal[2]) > 0.5:  # a face looking up or down has no upright
                continue
            t = math.radians(d["angle_deg"])
            top = R @ (-math.sin(t) * u + math.cos(t) * v)  # the decal's +v in the world
            up_in_face = np.array([0, 0, 1.0]) - normal * normal[2]
            cos = top @ up_in_face / np.linalg.norm(up_in_face)
            assert cos >= math.cos(math.radians(25)) - 1e-9
            checked += 1
    assert checked > 100


def test_malformed_registry_names_the_file(tmp_path):
    from parcel3d.core.assets.registry import Registry

    (tmp_path / "assets").mkdir()
    path = tmp_path / "assets" / "registry.json"
    path.write_text('{"version": 1, "assets": {"board:0000": {}}')
    with pytest.raises(ConfigError, match="registry.json: not valid JSON"):
        Registry.load(tmp_path)
    path.write_text('{"version": 7, "assets": {}}')
    with pytest.raises(ConfigError, match="registry.json: not an asset registry of version 1"):
        Registry.load(tmp_path)
    path.write_text('{"version": 1, "assets": {"board:0000": {"kind": "board", "files": {"image": "../../etc/x"}}}}')
    with pytest.raises(ConfigError, match="leads outside|must be a relative path inside"):
        Registry.load(tmp_path).path("board:0000", "image")


def _rasterize_uv_one_by_one(uvs, face_uvs, size):
    """The reference: each triangle drawn in turn over its bounding box (later ones win shared texels)."""
    w, h = size
    px = np.stack([uvs[face_uvs][..., 0] * w, (1.0 - uvs[face_uvs][..., 1]) * h], axis=-1)
    triangle, bary = np.full((h, w), -1, np.int64), np.zeros((h, w, 3))
    for k, ((ax, ay), (bx, by), (cx, cy)) in enumerate(px):
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if abs(area) < 1e-12:
            continue
        for row in range(h):
            for col in range(w):
                gx, gy = col + 0.5, row + 0.5
                w0 = ((bx - gx) * (cy - gy) - (by - gy) * (cx - gx)) / area
                w1 = ((cx - gx) * (ay - gy) - (cy - gy) * (ax - gx)) / area
                w2 = 1.0 - w0 - w1
                if w0 >= 0 and w1 >= 0 and w2 >= 0:
                    triangle[row, col], bary[row, col] = k, (w0, w1, w2)
    return triangle, bary


def test_rasterize_uv_equals_drawing_each_triangle_in_turn():
    rng = np.random.default_rng(3)
    size = (24, 16)
    # a grid whose corners sit on texel centres (shared edges through texels: ties), overlapping random
    # triangles, one degenerate and one outside the texture
    g = np.array([[(x + 0.5) / 24, 1 - (y + 0.5) / 16] for y in (1, 7, 13) for x in (2, 9, 20)])
    grid = [(0, 1, 4), (0, 4, 3), (1, 2, 5), (1, 5, 4), (3, 4, 7), (3, 7, 6), (4, 5, 8), (4, 8, 7)]
    rand = rng.uniform(-0.1, 1.1, (12, 2))
    uvs = np.concatenate([g, rand, [[0.5, 0.5], [0.6, 0.6], [0.7, 0.7], [1.5, 1.5], [1.6, 1.5], [1.5, 1.7]]])
    n = len(g)
    faces = np.array(grid + [(n + i, n + i + 1, n + i + 2) for i in range(0, 12, 3)]
                     + [(n + 12, n + 13, n + 14), (n + 15, n + 16, n + 17)])
    tri, bary = rasterize_uv(uvs, faces, size)
    ref_tri, ref_bary = _rasterize_uv_one_by_one(uvs, faces, size)
    assert (tri >= 0).sum() > 100 and len(np.unique(tri)) > 8  # not vacuous: most triangles drawn
    assert np.array_equal(tri, ref_tri) and np.array_equal(bary, ref_bary)  # bit for bit


def test_water_stains_and_scuffs_are_painted_where_they_lie_on_the_face():
    from parcel3d.core.damage.surface import STAIN_RAGGED

    verts, faces, uvs, maps = _box_mesh()
    base = np.full((SIZE, SIZE, 3), 0.5)  # a printed face's mid tone
    stain = {"kind": "water", "face": "+z", "centre_m": [0.05, -0.02], "radius_m": 0.06, "darken": 0.6, "seed": 1}
    scuff = {"kind": "scuff", "face": "+x", "centre_m": [0.0, 0.0], "length_m": 0.2, "width_m": 0.04,
             "angle_deg": 0.0, "strength": 0.5, "seed": 2}
    texture, covered = paint(verts, faces, uvs, faces, np.eye(4), EXTENTS, (SIZE, SIZE), base=base,
                             marks=[stain, scuff])
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    uv = np.stack([(xs + 0.5) / SIZE, 1 - (ys + 0.5) / SIZE], axis=-1).reshape(-1, 2)

    def on_face(face):
        """Texels of a face's island and their 3D points, by the test's own island maps."""
        origin, A = maps[face]
        fu = (uv - origin) @ np.linalg.inv(A).T
        w, h = face_extents(EXTENTS, face)
        inside = ((np.abs(fu[:, 0]) < w / 2 - 2 / SIZE) & (np.abs(fu[:, 1]) < h / 2 - 2 / SIZE)).reshape(SIZE, SIZE)
        points = np.array([_face_point(face, u, v) for u, v in fu.reshape(-1, 2)]).reshape(SIZE, SIZE, 3)
        return inside & covered, points

    top, p = on_face("+z")
    r = np.hypot(p[..., 0] - 0.05, p[..., 1] + 0.02)  # +z: the face's first axis is x, its second y
    core = top & (r < 0.06 * (1 - STAIN_RAGGED) * 0.95)
    dry = top & (r > 0.06 * (1 + STAIN_RAGGED) * 1.05)
    assert core.sum() > 100 and dry.sum() > 100
    assert np.allclose(texture[core], 0.5 * 0.6) and np.allclose(texture[dry], 0.5)
    side, p = on_face("+x")  # +x: the face's first axis is y, its second z; the scuff runs along y
    middle = side & (np.abs(p[..., 1]) < 0.03) & (np.abs(p[..., 2]) < 0.006)
    away = side & (np.abs(p[..., 2]) > 0.03)
    assert middle.sum() > 10 and (texture[middle].mean(-1) > 0.5 + 0.02).all()  # rubbed paler
    assert np.allclose(texture[away], 0.5)


def test_a_torn_label_corner_shows_the_board_where_the_tear_lies():
    from parcel3d.core.look.decals import TEAR_FIBRES, TEAR_WOBBLE

    verts, faces, uvs, maps = _box_mesh()
    red = np.zeros((8, 12, 4))
    red[..., 0] = red[..., 3] = 1.0
    placement = Placement(centre=(0.04, -0.01), size=(0.2, 0.15), angle_deg=20.0)
    torn = {"corner": 0, "fraction": 0.45, "seed": 4}
    texture, covered = paint(verts, faces, uvs, faces, np.eye(4), EXTENTS, (SIZE, SIZE),
                             base=np.full((SIZE, SIZE, 3), 0.5), decals=[Decal("+y", placement, red, torn=torn)])
    # independent: texel -> island's inverse map -> face (u, v) -> the label's own (fx, fy), top left (0, 0)
    origin, A = maps["+y"]
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    uv = np.stack([(xs + 0.5) / SIZE, 1 - (ys + 0.5) / SIZE], axis=-1).reshape(-1, 2)
    rel = (uv - origin) @ np.linalg.inv(A).T - placement.centre
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    local = np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c], axis=1)
    fx, fy = (local[:, 0] / 0.2 + 0.5).reshape(SIZE, SIZE), (0.5 - local[:, 1] / 0.15).reshape(SIZE, SIZE)
    margin = 1.5 / SIZE / 0.8 / 0.15  # a texel and a half, in label heights
    on_label = (fx > margin) & (fx < 1 - margin) & (fy > margin) & (fy < 1 - margin) & covered
    gone = on_label & (fx + fy < 0.45 * (1 - TEAR_WOBBLE) - margin)
    kept = on_label & (fx + fy > 0.45 * (1 + TEAR_WOBBLE) * (1 + TEAR_FIBRES) + margin)
    assert gone.sum() > 20 and kept.sum() > 200
    assert np.allclose(texture[gone], 0.5)  # the board shows where the corner was torn off
    red_texel = (texture[..., 0] > 0.99) & (texture[..., 1] < 0.01)
    assert red_texel[kept].all()
    between = on_label & ~gone & ~kept
    assert (texture[between].min(-1) > 0.85).any()  # white paper fibres along the tear
    # the damage mask asks the same tear at the same surface points: it marks what was painted
    from parcel3d.core.scenes.damage_mask import torn_label_marked

    fu = ((uv - origin) @ np.linalg.inv(A).T).reshape(SIZE, SIZE, 2)
    points = np.array([_face_point("+y", u, v) for u, v in fu[on_label]])
    marked = torn_label_marked(points, np.full(len(points), 2), [
        {"face": "+y", "centre": list(placement.centre), "size": list(placement.size), "angle_deg": 20.0, "torn": torn}])
    assert (marked == ~red_texel[on_label]).mean() > 0.99
