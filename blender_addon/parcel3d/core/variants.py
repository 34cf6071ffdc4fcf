"""Anisotropically scaled variants of picked models (scale along the model's own box axes)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .errors import MeshError
from .objio import write_text_atomic


@dataclass(frozen=True)
class VariantParams:
    """The manifest's ``variants`` block: count and the triangular scale distribution."""

    per_model: int = 10
    scale_low: float = 0.5
    scale_mode: float = 1.0
    scale_high: float = 2.0

    @classmethod
    def from_dict(cls, d: dict) -> "VariantParams":
        return cls(**{k: type(getattr(cls, k))(v) for k, v in d.items()})


def stable_int(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:4], "big")


def scale_factors(seed: int, model: str, index: int, params: VariantParams = VariantParams()) -> np.ndarray:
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


def link_or_copy(src: os.PathLike | str, dst: os.PathLike | str) -> None:
    """Hard-link ``src`` to ``dst`` (same disk), else copy; atomic either way."""
    dst = os.fspath(dst)
    tmp = f"{dst}.tmp-{os.getpid()}"
    if os.path.lexists(tmp):
        os.unlink(tmp)
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def _record_matches(path: Path, expected: dict) -> bool:
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return {k: old.get(k) for k in expected} == expected


def build_model_variants(entry: dict, out_dir: os.PathLike | str, seed: int,
                         params: VariantParams = VariantParams()) -> tuple[dict, bool]:
    """Write ``out_dir/<model>/model_NN.obj`` (+ ``model.mtl``, texture link, ``variants.json``).

    ``variants.json`` is written last, so its presence marks a finished model; a finished
    model with the same source and parameters is skipped. Returns (record, was_skipped).
    """
    folder = Path(out_dir) / entry["name"]
    record_path = folder / "variants.json"
    files = entry["files"]
    key = {
        "model": entry["name"],
        "source_sha256": files["mesh"]["sha256"],
        "seed": int(seed),
        "params": asdict(params),
    }
    if _record_matches(record_path, key):
        return json.loads(record_path.read_text(encoding="utf-8")), True
    mesh_path = Path(files["mesh"]["path"])
    try:
        obj_text = mesh_path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise MeshError(mesh_path, f"cannot read: {exc.strerror or exc}") from None
    folder.mkdir(parents=True, exist_ok=True)
    texture_name = None
    if "texture" in files:
        src = Path(files["texture"]["path"])
        texture_name = "texture" + src.suffix.lower()
        link_or_copy(src, folder / texture_name)
    mtl_text = "newmtl material_0\nKd 1.000000 1.000000 1.000000\n"
    if "mtl" in files:
        mtl_text = Path(files["mtl"]["path"]).read_text(encoding="utf-8", errors="replace")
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
            "factors": [round(float(f), 9) for f in factors],
            "matrix": (np.round(matrix, 9) + 0.0).tolist(),
            "extents_m": [round(float(e), 9) for e in extents * factors],
        })
    record = {**key, "texture": texture_name, "obb": entry["obb"], "variants": variants}
    write_text_atomic(record_path, json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record, False
