"""Wavefront OBJ reading and writing with strict, one-line errors.

Only what datasets need: positions, UVs, normals, polygon faces (fan-triangulated),
``mtllib`` / ``usemtl``. Truncated lines, dangling indices and non-finite numbers are errors
that name the file and line instead of silently producing a different mesh.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from .atomic import write_text_atomic
from ..errors import MeshError, Parcel3DError
from ..tolerances import MAX_MESH_BYTES
from .safeio import read_bytes

_HEADER_COUNT = re.compile(r"#\s*(Vertices|Faces)\s*:\s*(\d+)\s*$", re.IGNORECASE)


@dataclass
class ObjMesh:
    """A triangulated OBJ.

    Attributes
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int, 0-based indices into ``vertices``
    uvs : (k, 2) float, may be empty
    face_uvs : (m, 3) int into ``uvs``, or None when the faces have no UVs
    normals : (j, 3) float, may be empty
    face_normals_idx : (m, 3) int into ``normals``, or None
    face_material : (m,) int into ``material_names``
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    face_uvs: np.ndarray | None
    normals: np.ndarray
    face_normals_idx: np.ndarray | None
    face_material: np.ndarray
    material_names: list[str] = field(default_factory=list)
    mtllibs: list[str] = field(default_factory=list)


def _floats(tokens: list[str], want: int, path, lineno: int, what: str) -> list[float]:
    if len(tokens) < want:
        raise MeshError(path, f"line {lineno}: {what} has {len(tokens)} of {want} numbers (truncated file?)")
    try:
        return [float(t) for t in tokens[:want]]
    except ValueError:
        raise MeshError(path, f"line {lineno}: {what} has a non-number in {' '.join(tokens)!r}") from None


_ROW = re.compile(r"^(v|vt|vn|f) (.*)$", re.M)
#: A line the fast path does not take: anything but a known tag at the line's start, a comment or blank.
_ODD = re.compile(r"^(?!(?:v|vt|vn|f|o|g|s|l|p|usemtl|mtllib)(?:[ \t]|\r?$)|#|[^\S\n]*$)", re.M)
_HEADER_LINES = re.compile(r"^#\s*(Vertices|Faces)\s*:\s*(\d+)\s*$", re.M | re.I)
_USEMTL = re.compile(r"^usemtl(?:[ \t](.*))?$", re.M)
_MTLLIB = re.compile(r"^mtllib(?:[ \t](.*))?$", re.M)


def _numbers(text: str, dtype, count: int) -> np.ndarray | None:
    """``count`` numbers separated by blanks, parsed in C; None when there are not exactly that many."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # only the binary mode of fromstring is deprecated
            out = np.fromstring(text, dtype=dtype, sep=" ")
    except ValueError:
        return None
    return out if out.size == count and len(text.split()) == count else None


def _parse_fast(text: str) -> ObjMesh | None:
    """The common case, vectorised: triangles with one corner format, positive in-range indices,
    three numbers per vertex, lines that start with their tag. None for anything else
    (:func:`parse_obj` then parses line by line and names the problem); both give the same arrays."""
    if _ODD.search(text) or len(_USEMTL.findall(text)) > 64:
        return None  # anything unusual (tabs, leading blanks, unknown tags, many materials): the careful parser
    by_tag: dict[str, list[str]] = {"v": [], "vt": [], "vn": [], "f": []}
    for tag, rest in _ROW.findall(text):
        by_tag[tag].append(rest)
    v, vt, vn, f = by_tag["v"], by_tag["vt"], by_tag["vn"], by_tag["f"]
    declared = {m.group(1).lower(): int(m.group(2)) for m in _HEADER_LINES.finditer(text)}
    mat_names, mat_index = [], {}
    mtllibs = [(m.group(1) or "").strip() for m in _MTLLIB.finditer(text)]
    f_mat = np.full(len(f), -1, np.int64)
    for m in _USEMTL.finditer(text):  # a material applies to the faces after it
        name = (m.group(1) or "").strip()
        if name not in mat_index:
            mat_index[name] = len(mat_names)
            mat_names.append(name)
        f_mat[text.count("\nf ", 0, m.start()) + text.startswith("f "):] = mat_index[name]
    arrays = {}
    for tag, rows, width in (("v", v, 3), ("vt", vt, 2), ("vn", vn, 3)):
        numbers = _numbers(" ".join(rows), np.float64, width * len(rows))
        if numbers is None:
            return None
        arrays[tag] = numbers.reshape(-1, width)
    faces_text = " ".join(f)
    if not f:
        return None
    first = faces_text.split(None, 1)[0]
    corners = 3 * len(f)
    slashes, double = first.count("/"), "//" in first
    if faces_text.count("/") != slashes * corners or faces_text.count("//") != (corners if double else 0):
        return None
    fields = 2 if double else slashes + 1
    idx = _numbers(faces_text.replace("//", " ").replace("/", " "), np.int64, fields * corners)
    if idx is None or (idx <= 0).any():
        return None
    idx = idx.reshape(-1, 3, fields) - 1
    slots = {"v": 0, "vt": 1 if fields >= 2 and not double else None, "vn": 1 if double else 2 if fields == 3 else None}
    out = {}
    for tag, slot in slots.items():
        if slot is None:
            continue
        if idx[..., slot].max() >= len(arrays[tag]):
            return None
        out[tag] = idx[..., slot]
    if declared.get("vertices", len(v)) != len(v) or declared.get("faces", len(f)) != len(f):
        return None
    return ObjMesh(vertices=arrays["v"], faces=out["v"], uvs=arrays["vt"], face_uvs=out.get("vt"),
                   normals=arrays["vn"], face_normals_idx=out.get("vn"), face_material=f_mat,
                   material_names=mat_names, mtllibs=mtllibs)


def parse_obj(text: str, path: os.PathLike | str | None = None) -> ObjMesh:
    """Parse OBJ text. Raises :class:`MeshError` (one line: file, line, problem)."""
    fast = _parse_fast(text)
    if fast is not None:
        return fast
    spath = None if path is None else os.fspath(path)
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    f_v: list[tuple[int, int, int]] = []
    f_t: list[tuple[int, int, int]] = []
    f_n: list[tuple[int, int, int]] = []
    f_mat: list[int] = []
    mat_names: list[str] = []
    mat_index: dict[str, int] = {}
    mtllibs: list[str] = []
    current_mat = -1
    has_t = has_n = None  # decided by the first face; mixed files drop that attribute

    def resolve(tok: str, count: int, lineno: int, what: str) -> int:
        try:
            i = int(tok)
        except ValueError:
            raise MeshError(spath, f"line {lineno}: bad {what} index {tok!r}") from None
        j = i - 1 if i > 0 else count + i
        if i == 0 or not 0 <= j < count:
            raise MeshError(spath, f"line {lineno}: {what} index {i} out of range (only {count} defined; truncated file?)")
        return j

    declared: dict[str, int] = {}  # "# Vertices: N" / "# Faces: N" headers (GSO's encoder writes them)
    face_lines = 0
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if line[0] == "#":
            m = _HEADER_COUNT.match(line)
            if m:
                declared[m.group(1).lower()] = int(m.group(2))
            continue
        tokens = line.split()
        tag = tokens[0]
        if tag == "v":
            verts.append(_floats(tokens[1:], 3, spath, lineno, "vertex"))
        elif tag == "vt":
            uvs.append(_floats(tokens[1:], 2, spath, lineno, "texture coordinate"))
        elif tag == "vn":
            normals.append(_floats(tokens[1:], 3, spath, lineno, "normal"))
        elif tag == "f":
            corners = tokens[1:]
            if len(corners) < 3:
                raise MeshError(spath, f"line {lineno}: face has {len(corners)} corners (truncated file?)")
            vi, ti, ni = [], [], []
            for c in corners:
                parts = c.split("/")
                if len(parts) > 3 or parts[0] == "":
                    raise MeshError(spath, f"line {lineno}: malformed face corner {c!r}")
                vi.append(resolve(parts[0], len(verts), lineno, "vertex"))
                ti.append(resolve(parts[1], len(uvs), lineno, "texture coordinate") if len(parts) > 1 and parts[1] else -1)
                ni.append(resolve(parts[2], len(normals), lineno, "normal") if len(parts) > 2 and parts[2] else -1)
            if len({t >= 0 for t in ti}) > 1 or len({n >= 0 for n in ni}) > 1:
                raise MeshError(spath, f"line {lineno}: face mixes corners with and without texture/normal indices (truncated file?)")
            face_lines += 1
            this_t, this_n = ti[0] >= 0, ni[0] >= 0
            has_t = this_t if has_t is None else (has_t and this_t)
            has_n = this_n if has_n is None else (has_n and this_n)
            for k in range(1, len(corners) - 1):  # fan triangulation
                f_v.append((vi[0], vi[k], vi[k + 1]))
                f_t.append((ti[0], ti[k], ti[k + 1]))
                f_n.append((ni[0], ni[k], ni[k + 1]))
                f_mat.append(current_mat)
        elif tag == "usemtl":
            name = line[len("usemtl"):].strip()
            if name not in mat_index:
                mat_index[name] = len(mat_names)
                mat_names.append(name)
            current_mat = mat_index[name]
        elif tag == "mtllib":
            mtllibs.append(line[len("mtllib"):].strip())
        # o, g, s, l, p and vendor extensions carry nothing we need

    for what, found in (("vertices", len(verts)), ("faces", face_lines)):
        if what in declared and declared[what] != found:
            raise MeshError(spath, f"header declares {declared[what]} {what} but the file has {found} (truncated file?)")
    vertices = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(f_v, dtype=np.int64).reshape(-1, 3)
    return ObjMesh(
        vertices=vertices,
        faces=faces,
        uvs=np.asarray(uvs, dtype=np.float64).reshape(-1, 2),
        face_uvs=np.asarray(f_t, dtype=np.int64).reshape(-1, 3) if has_t else None,
        normals=np.asarray(normals, dtype=np.float64).reshape(-1, 3),
        face_normals_idx=np.asarray(f_n, dtype=np.int64).reshape(-1, 3) if has_n else None,
        face_material=np.asarray(f_mat, dtype=np.int64),
        material_names=mat_names,
        mtllibs=mtllibs,
    )


def read_obj(path: os.PathLike | str) -> ObjMesh:
    """Read an OBJ file; see :func:`parse_obj`."""
    try:
        raw = read_bytes(path, max_bytes=MAX_MESH_BYTES, what="mesh")
    except Parcel3DError as exc:
        raise MeshError(exc.path, exc.problem) from None
    if not raw.strip():
        raise MeshError(path, "file is empty")
    return parse_obj(raw.decode("utf-8", errors="replace"), path)


def _fmt(x: float) -> str:
    return f"{x:.6f}" if math.isfinite(x) else "nan"


def write_obj(path: os.PathLike | str, vertices: np.ndarray, faces: np.ndarray, *,
              uvs: np.ndarray | None = None, face_uvs: np.ndarray | None = None,
              normals: np.ndarray | None = None, face_normals_idx: np.ndarray | None = None,
              mtllib: str | None = None, material: str | None = None, header: str = "") -> None:
    """Write a triangle OBJ atomically (temp file in the same folder, then rename).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int, 0-based
    uvs : (k, 2) float, optional; ``face_uvs`` (m, 3) int indexes it
    normals : (j, 3) float, optional; ``face_normals_idx`` (m, 3) int indexes it
    """
    lines = [f"# {h}" for h in header.splitlines()]
    if mtllib:
        lines.append(f"mtllib {mtllib}")
    lines += [f"v {_fmt(a)} {_fmt(b)} {_fmt(c)}" for a, b, c in np.asarray(vertices, float)]
    if uvs is not None and face_uvs is not None:
        lines += [f"vt {_fmt(a)} {_fmt(b)}" for a, b in np.asarray(uvs, float)]
    if normals is not None and face_normals_idx is not None:
        lines += [f"vn {_fmt(a)} {_fmt(b)} {_fmt(c)}" for a, b, c in np.asarray(normals, float)]
    if material:
        lines.append(f"usemtl {material}")
    f = np.asarray(faces, np.int64) + 1
    t = None if uvs is None or face_uvs is None else np.asarray(face_uvs, np.int64) + 1
    n = None if normals is None or face_normals_idx is None else np.asarray(face_normals_idx, np.int64) + 1
    for i in range(len(f)):
        if t is not None and n is not None:
            lines.append("f " + " ".join(f"{f[i, k]}/{t[i, k]}/{n[i, k]}" for k in range(3)))
        elif t is not None:
            lines.append("f " + " ".join(f"{f[i, k]}/{t[i, k]}" for k in range(3)))
        elif n is not None:
            lines.append("f " + " ".join(f"{f[i, k]}//{n[i, k]}" for k in range(3)))
        else:
            lines.append(f"f {f[i, 0]} {f[i, 1]} {f[i, 2]}")
    write_text_atomic(path, "\n".join(lines) + "\n")
