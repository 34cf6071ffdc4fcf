"""Anisotropically scaled variants of picked models (scale along the model's own box axes)."""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .. import layout
from ..config.recipe import VariantSettings
from ..io.atomic import link_or_copy, write_text_atomic
from ..errors import MeshError, Parcel3DError
from ..io.hashing import content_key, stable_int
from ..tolerances import MAX_JSON_BYTES, MAX_MESH_BYTES
from ..assets.records import current_record, write_record
from ..io.rounding import rounded
from ..io.safeio import read_bytes


def scale_factors(seed: int, model: str, index: int, params: VariantSettings) -> np.ndarray:
    """Per-axis factors (3,) float ~ triangular(low, mode, high), from (seed, model, index) only."""
    rng = np.random.default_rng([int(seed), stable_int(model), int(index)])
    return rng.triangular(params.scale_low, params.scale_mode, params.scale_high, size=3)


def box_scale_matrix(obb_transform: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """(4, 4) matrix scaling by ``factors`` along the OBB's axes about its centre.

    ``obb_transform`` is box frame -> mesh frame; the box's x, y, z get factors[0..2].
    """
    t = np.asarray(obb_transform, float)
    return t @ np.diag([*np.asarray(factors, float), 1.0]) @ np.linalg.inv(t)


def _fmt(x: float) -> str:
    return f"{x:.6f}"


def transform_obj_text(text: str, matrix: np.ndarray, mtllib: str | None = None) -> str:
    """Apply ``matrix`` (4, 4) to an OBJ's ``v`` and ``vn`` lines; keep every other line.

    UVs, faces, groups and materials survive unchanged, so textures stay mapped. Normals use
    the inverse transpose and are renormalised. ``mtllib``, if given, replaces the library name.
    """
    m = np.asarray(matrix, float)
    lin, off = m[:3, :3], m[:3, 3]
    nrm = np.linalg.inv(lin).T
    out = []
    for line in text.splitlines():
        tokens = line.split()
        if tokens and tokens[0] == "v":
            p = lin @ np.array([float(x) for x in tokens[1:4]]) + off
            out.append("v " + " ".join(_fmt(x) for x in p) + ("" if len(tokens) <= 4 else " " + " ".join(tokens[4:])))
        elif tokens and tokens[0] == "vn":
            n = nrm @ np.array([float(x) for x in tokens[1:4]])
            length = np.linalg.norm(n)
            n = n / length if length > 0 else n
            out.append("vn " + " ".join(_fmt(x) for x in n))
        elif tokens and tokens[0] == "mtllib" and mtllib is not None:
            out.append(f"mtllib {mtllib}")
        else:
            out.append(line)
    return "\n".join(out) + "\n"


def rewrite_mtl(text: str, texture_name: str | None) -> str:
    """Point every ``map_*`` line at ``texture_name`` (or drop them when there is no texture)."""
    out = []
    for line in text.splitlines():
        tokens = line.split()
        if tokens and tokens[0].lower().startswith("map_"):
            if texture_name is None:
                continue
            out.append(" ".join(tokens[:-1] + [texture_name]))
        else:
            out.append(line)
    return "\n".join(out) + "\n"


#: Bump when the variant files' content changes for the same inputs.
VARIANTS_STAGE = 2


def build_model_variants(entry: dict, files: dict[str, str], out_dir: os.PathLike | str, seed: int,
                         params: VariantSettings) -> tuple[dict, bool]:
    """Write ``out_dir/<model>/model_NN.obj`` (+ ``model.mtl``, texture link, ``variants.json``).

    ``files`` maps the entry's roles to their (checked) paths. ``variants.json`` is written
    last; a model whose record has this key and intact outputs is skipped. Returns
    (record, was_skipped).
    """
    folder = Path(out_dir) / entry["name"]
    record_path = folder / layout.VARIANTS_RECORD
    key = content_key({"stage": VARIANTS_STAGE, "model": entry["name"], "seed": int(seed), "params": asdict(params),
                       "sources": {role: f["sha256"] for role, f in sorted(entry["files"].items())
                                   if role in ("mesh", "mtl", "texture")}, "obb": entry["obb"]})
    done = current_record(record_path, key)
    if done is not None:
        return done, True
    obj_text = read_obj_text(files["mesh"])
    folder.mkdir(parents=True, exist_ok=True)
    texture_name = None
    if "texture" in files:
        src = Path(files["texture"])
        texture_name = "texture" + src.suffix.lower()
        link_or_copy(src, folder / texture_name)
    mtl_text = "newmtl material_0\nKd 1.000000 1.000000 1.000000\n"
    if "mtl" in files:
        mtl_text = read_bytes(files["mtl"], max_bytes=MAX_JSON_BYTES, what="material").decode("utf-8", "replace")
    if texture_name and "map_Kd" not in mtl_text:
        mtl_text += f"map_Kd {texture_name}\n"
    write_text_atomic(folder / "model.mtl", rewrite_mtl(mtl_text, texture_name))
    obb_t = np.asarray(entry["obb"]["transform"], float)
    extents = np.asarray(entry["obb"]["extents"], float)
    variants = []
    for i in range(params.per_model):
        factors = scale_factors(seed, entry["name"], i, params)
        matrix = box_scale_matrix(obb_t, factors)
        name = f"model_{i:02d}.obj"
        write_text_atomic(folder / name, transform_obj_text(obj_text, matrix, mtllib="model.mtl"))
        variants.append({
            "index": i,
            "file": name,
            "factors": rounded(factors),
            "matrix": rounded(matrix),
            "extents_m": rounded(extents * factors),
        })
    record = {"key": key, "model": entry["name"], "seed": int(seed), "params": asdict(params), "texture": texture_name,
              "obb": entry["obb"], "variants": variants}
    outputs = [v["file"] for v in variants] + ["model.mtl"] + ([texture_name] if texture_name else [])
    return write_record(record_path, record, outputs), False


def read_obj_text(path: os.PathLike | str) -> str:
    try:
        return read_bytes(path, max_bytes=MAX_MESH_BYTES, what="mesh").decode("utf-8", errors="replace")
    except Parcel3DError as exc:
        raise MeshError(exc.path, exc.problem) from None
