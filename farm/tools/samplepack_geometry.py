"""Procedural meshes for the sample pack: rounded boxes, near-boxes and non-box distractors.

Every builder returns ``(vertices (n, 3) float, faces (m, 3) int, uvs (k, 2) float,
face_uvs (m, 3) int)`` in a Y-up frame centred on the origin, in metres, outward-oriented.
"""

from __future__ import annotations

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

# UV cells of a box's six faces: 3 columns x 2 rows of the texture.
_CELL = (1 / 3, 1 / 2)


def _grid_faces(rows: int, cols: int, offset: int = 0, closed: bool = False) -> np.ndarray:
    """Quads of a (rows+1) x (cols+1) vertex grid as triangles (wrapping columns if closed)."""
    width = cols if closed else cols + 1
    out = []
    for i in range(rows):
        for j in range(cols):
            a = offset + i * width + j
            b = offset + i * width + (j + 1) % width if closed else a + 1
            c, d = b + width, a + width
            out += [(a, b, c), (a, c, d)]
    return np.asarray(out, dtype=np.int64)


def rounded_box(size, radius: float, n: int = 12, bulge: float = 0.0) -> Mesh:
    """Box of edge lengths ``size`` with rounded edges; ``bulge`` puffs each face outwards."""
    h = np.asarray(size, float) / 2
    inner = np.maximum(h - radius, 0)
    s = np.linspace(-1, 1, n + 1)
    uu, vv = np.meshgrid(s, s, indexing="ij")
    verts, uvs, faces = [], [], []
    for k, (axis, sign) in enumerate([(a, sg) for a in range(3) for sg in (1, -1)]):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        if sign < 0:
            b, c = c, b
        q = np.zeros((uu.size, 3))
        q[:, axis] = sign
        q[:, b], q[:, c] = uu.ravel(), vv.ravel()
        q *= h
        clamp = np.clip(q, -inner, inner)
        d = q - clamp
        length = np.linalg.norm(d, axis=1, keepdims=True)
        p = clamp + np.where(length > 0, radius * d / np.maximum(length, 1e-12), d)
        if bulge:
            r = p / h
            for a in range(3):
                o1, o2 = (a + 1) % 3, (a + 2) % 3
                p[:, a] *= 1 + bulge * np.clip(1 - r[:, o1] ** 2, 0, 1) * np.clip(1 - r[:, o2] ** 2, 0, 1)
        cell = np.array([(k % 3) * _CELL[0], (k // 3) * _CELL[1]])
        uv = cell + (0.02 + 0.96 * (np.stack([uu.ravel(), vv.ravel()], 1) + 1) / 2) * _CELL
        faces.append(_grid_faces(n, n, offset=len(verts) * (n + 1) ** 2))
        verts.append(p)
        uvs.append(uv)
    v = np.concatenate(verts)
    f = np.concatenate(faces)
    uv = np.concatenate(uvs)
    f = f[:, ::-1]  # the (u, v) grids above wind inwards
    # Weld shared positions (real GSO meshes share positions and split only the UVs).
    key = np.round(v, 9)
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)[f], uv, f


def revolve(profile, segments: int = 48, squareness: float = 2.0) -> Mesh:
    """Surface of revolution of ``profile`` [(radius, y), ...] from bottom pole to top pole.

    ``squareness`` > 2 gives a rounded-square (superellipse) cross-section instead of a circle.
    """
    profile = np.asarray(profile, float)
    theta = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ct, st = np.cos(theta), np.sin(theta)
    if squareness != 2.0:
        norm = (np.abs(ct) ** squareness + np.abs(st) ** squareness) ** (1 / squareness)
        ct, st = ct / norm, st / norm
    rings = profile[1:-1]
    verts = [np.array([[0, profile[0, 1], 0]])]
    for r, y in rings:
        verts.append(np.stack([r * ct, np.full(segments, y), r * st], axis=1))
    verts.append(np.array([[0, profile[-1, 1], 0]]))
    v = np.concatenate(verts)
    top = len(v) - 1
    faces = [(0, 1 + (j + 1) % segments, 1 + j) for j in range(segments)]
    if len(rings) > 1:
        faces += [tuple(f) for f in _grid_faces(len(rings) - 1, segments, offset=1, closed=True)[:, ::-1]]
    last = 1 + (len(rings) - 1) * segments
    faces += [(top, last + j, last + (j + 1) % segments) for j in range(segments)]
    f = np.asarray(faces, dtype=np.int64)
    return v, f, spherical_uvs(v), f.copy()


def spherical_uvs(v: np.ndarray) -> np.ndarray:
    span = np.ptp(v[:, 1]) or 1.0
    u = 0.5 + np.arctan2(v[:, 2], v[:, 0]) / (2 * np.pi)
    t = (v[:, 1] - v[:, 1].min()) / span
    return np.stack([u, 0.05 + 0.9 * t], axis=1)


def sphere_profile(radius: float, y0: float = 0.0, steps: int = 24):
    a = np.linspace(-np.pi / 2, np.pi / 2, steps + 1)
    return [(radius * np.cos(t), y0 + radius * np.sin(t)) for t in a]


def torus(major: float, minor: float, segments: int = 48, sides: int = 20) -> Mesh:
    u = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    w = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    r = major + minor * np.cos(ww)
    v = np.stack([r * np.cos(uu), minor * np.sin(ww), r * np.sin(uu)], -1).reshape(-1, 3)
    faces = []
    for i in range(segments):
        for j in range(sides):
            a = i * sides + j
            b = i * sides + (j + 1) % sides
            c = ((i + 1) % segments) * sides + (j + 1) % sides
            d = ((i + 1) % segments) * sides + j
            faces += [(a, b, c), (a, c, d)]
    f = np.asarray(faces, dtype=np.int64)
    return v, f, spherical_uvs(v), f.copy()


def combine(*parts: Mesh) -> Mesh:
    vs, fs, uvs, fus = [], [], [], []
    nv = nt = 0
    for v, f, uv, fu in parts:
        vs.append(v)
        fs.append(f + nv)
        uvs.append(uv)
        fus.append(fu + nt)
        nv += len(v)
        nt += len(uv)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(uvs), np.concatenate(fus)


def moved(mesh: Mesh, offset=(0, 0, 0), scale=(1, 1, 1)) -> Mesh:
    v, f, uv, fu = mesh
    return v * np.asarray(scale, float) + np.asarray(offset, float), f, uv, fu


def build(spec: dict) -> Mesh:
    """The mesh of one product of ``assets/sample_pack/products.json``."""
    sx, sy, sz = spec["size"]
    shape = spec["shape"]
    if shape == "box":
        return rounded_box((sx, sy, sz), spec.get("round", 0.003))
    if shape == "pillow":
        return rounded_box((sx, sy, sz), spec["round"], bulge=spec["bulge"])
    if shape == "tub":
        r = sx / 2
        t = spec["taper"]
        lip = 0.92
        prof = [(0, 0), (r * t * 0.96, 0), (r * t, sy * 0.04), (r * (t + (1 - t) * 0.5), sy * 0.5), (r, sy * 0.93),
                (r * 1.02, sy), (r * lip, sy), (0, sy)]
        return moved(revolve(prof, 64, spec["squareness"]), scale=(1, 1, sz / sx), offset=(0, -sy / 2, 0))
    if shape == "mug":
        r = sx / 2
        body = revolve([(0, 0), (r * 0.95, 0), (r, sy * 0.05), (r, sy), (0, sy)], 48)
        handle = moved(torus(sy * 0.28, r * 0.12, 32, 12), offset=(r * 1.05, sy * 0.5, 0))
        hv, hf, huv, hfu = handle
        hv = hv[:, [0, 2, 1]] * np.array([1, 1, 1]) + np.array([0, 0, 0])  # ring in the x-y plane
        hv[:, 1] = hv[:, 1] - hv[:, 1].mean() + sy * 0.5
        return moved(combine(body, (hv, hf[:, ::-1], huv, hfu[:, ::-1])), offset=(0, -sy / 2, 0))
    if shape == "bottle":
        r = sx / 2
        prof = [(0, 0), (r * 0.9, 0), (r, sy * 0.03), (r, sy * 0.6), (r * 0.85, sy * 0.7), (r * 0.4, sy * 0.82),
                (r * 0.32, sy * 0.9), (r * 0.34, sy * 0.93), (r * 0.34, sy), (0, sy)]
        return moved(revolve(prof, 48), offset=(0, -sy / 2, 0))
    if shape == "ball":
        return revolve(sphere_profile(sx / 2), 48)
    if shape == "snowman":
        r = sx / 2
        body = revolve(sphere_profile(r, r), 40)
        mid = revolve(sphere_profile(r * 0.7, 2 * r + r * 0.45), 40)
        head = revolve(sphere_profile(r * 0.5, 2 * r + r * 1.6), 40)
        m = combine(body, mid, head)
        return moved(m, offset=(0, -m[0][:, 1].max() / 2, 0), scale=(1, sy / m[0][:, 1].max(), 1))
    if shape == "sneaker":
        v, f, uv, fu = revolve(sphere_profile(0.5), 48)
        v = v.copy()
        v[:, 1] = np.maximum(v[:, 1], -0.3)  # flat sole
        v[:, 1] += 0.25 * np.clip(v[:, 0], 0, None) ** 2 - 0.35 * np.clip(-v[:, 0], 0, None) * (v[:, 1] > 0)
        v *= np.array([sx, sy * 1.4, sz])
        v -= (v.max(0) + v.min(0)) / 2
        return v, f, uv, fu
    if shape == "cone":
        r = sx / 2
        base = rounded_box((sx, sy * 0.06, sz), 0.004, n=4)
        cone = revolve([(0, sy * 0.06), (r * 0.8, sy * 0.06), (r * 0.12, sy), (0, sy)], 48)
        return moved(combine(moved(base, offset=(0, sy * 0.03, 0)), cone), offset=(0, -sy / 2, 0))
    if shape == "torus":
        return torus(sx / 2 - sy / 2, sy / 2)
    if shape == "duck":
        body = moved(revolve(sphere_profile(0.5), 40), scale=(sx, sy * 0.55, sz))
        head = moved(revolve(sphere_profile(0.5), 32), scale=(sx * 0.45, sy * 0.45, sz * 0.5), offset=(sx * 0.25, sy * 0.45, 0))
        beak = moved(revolve([(0, 0), (0.5, 0), (0.05, 1), (0, 1)], 24), scale=(sx * 0.18, sy * 0.08, sz * 0.18))
        bv = beak[0][:, [1, 0, 2]] * np.array([1, -1, 1]) + np.array([sx * 0.45, sy * 0.5, 0])
        m = combine(body, head, (bv, beak[1], beak[2], beak[3]))
        v = m[0] - (m[0].max(0) + m[0].min(0)) / 2
        return v, m[1], m[2], m[3]
    raise ValueError(f"unknown sample-pack shape {shape!r}")
