"""Google Scanned Objects (GSO) model folders and zips: find the files, read the metadata.

A GSO model is a folder (or a zip of one) holding ``meshes/model.obj`` + ``model.mtl``,
``materials/textures/texture.png`` and ``metadata.pbtxt``. The ``.mtl`` says
``map_Kd texture.png`` although the image lives under ``materials/textures/``; the texture is
therefore looked up in a few known places. A missing texture is a warning, not an error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..io import pbtxt
from ..errors import MetadataError, ModelError, Parcel3DError
from ..io.images import check_image
from ..io.safeio import is_inside
from ..io.hashing import sha256_file
from ..io.safezip import ZipLimits, extract_zip

_MESH_CANDIDATES = ("meshes/model.obj", "model.obj")
_TEXTURE_DIRS = ("materials/textures", "meshes", "textures", "materials", ".")


@dataclass
class GsoModel:
    """What the catalog needs to know about one model (paths are absolute)."""

    name: str
    folder: Path
    mesh: Path
    mtl: Path | None
    texture: Path | None
    metadata: Path | None
    brand: str
    category: str
    description: str
    source: Path  # the folder or the zip it came from
    license: str = ""
    copyright: str = ""
    warnings: list[str] = field(default_factory=list)  # paths in them are relative to ``folder``

    def files(self) -> dict[str, str]:
        out = {"mesh": self.mesh, "mtl": self.mtl, "texture": self.texture, "metadata": self.metadata}
        return {k: str(v) for k, v in out.items() if v is not None}


def is_model_folder(path: Path) -> bool:
    return any((path / c).is_file() for c in _MESH_CANDIDATES) or (path / "metadata.pbtxt").is_file()


def discover(root: os.PathLike | str) -> list[Path]:
    """Model sources under a GSO root: model folders and ``.zip`` files, sorted by name.

    ``root`` may itself be one model folder or one zip. Raises :class:`ModelError` when the
    root cannot be listed; unreadable children are returned so that loading them reports them.
    """
    root = Path(root)
    if root.is_file() and root.suffix.lower() == ".zip":
        return [root]
    if not root.is_dir():
        raise ModelError(root, "GSO root is not a folder or zip")
    if is_model_folder(root):
        return [root]
    try:
        children = sorted(root.iterdir(), key=lambda p: p.name)
    except OSError as exc:
        raise ModelError(root, f"cannot list folder: {exc.strerror or exc}") from None
    out = []
    for child in children:
        if child.name.startswith("."):
            continue
        if child.suffix.lower() == ".zip" and child.is_file():
            out.append(child)
        elif child.is_dir() or (child.is_symlink() and not child.exists()):
            out.append(child)  # a dangling link is reported when loaded, not silently dropped
    return out


def _find_mtl_texture(mtl: Path) -> str | None:
    try:
        text = mtl.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    for line in text.splitlines():
        tokens = line.split()
        if tokens and tokens[0] == "map_Kd" and len(tokens) > 1:
            return tokens[-1]  # options (-s, -o ...) precede the file name
    return None


def locate_texture(folder: Path, mtl: Path | None) -> Path | None:
    """Find the diffuse texture named by ``mtl`` wherever GSO actually put it."""
    name = _find_mtl_texture(mtl) if mtl else None
    candidates = []
    if name:
        ref = Path(name.replace("\\", "/"))
        if mtl is not None:
            candidates.append(mtl.parent / ref)
        candidates += [folder / d / ref.name for d in _TEXTURE_DIRS]
    candidates += [folder / d / "texture.png" for d in _TEXTURE_DIRS]
    for c in candidates:  # a hostile .mtl may name "../../x": only files inside the model folder count
        if c.is_file() and is_inside(c, folder):
            return c.resolve()
    return None


def read_metadata(path: Path) -> dict:
    """Name, brand, category and description from a ``metadata.pbtxt``."""
    msg = pbtxt.parse_file(path)
    annotations = {}
    for ann in msg.all("annotations"):
        if not isinstance(ann, pbtxt.Message):
            raise MetadataError(path, "'annotations' must be a block with key and value")
        key, value = ann.first("key"), ann.first("value")
        if key is not None:
            annotations[str(key)] = "" if value is None else str(value)
    category = ""
    for cat in msg.all("categories"):
        if isinstance(cat, pbtxt.Message) and cat.first("first"):
            category = str(cat.first("first"))
            break
    name = msg.first("name")
    legal = msg.first("legal")
    legal = legal if isinstance(legal, pbtxt.Message) else pbtxt.Message()
    return {
        "license": str(legal.first("license", "")),
        "copyright": str(legal.first("copyright", "")),
        "name": None if name is None else str(name),
        "brand": annotations.get("brand", ""),
        "category": category,
        "description": str(msg.first("description", "")),
        "annotations": annotations,
    }


def load_model_folder(folder: os.PathLike | str, source: os.PathLike | str | None = None,
                      check_texture: bool = True) -> GsoModel:
    """Locate mesh, mtl, texture and metadata of one model folder.

    Raises :class:`ModelError` / :class:`MetadataError` naming the offending file.
    """
    given = Path(folder)
    try:
        os.listdir(given)
    except OSError as exc:
        link = f" (broken link to {os.readlink(given)})" if given.is_symlink() else ""
        raise ModelError(given, f"cannot read folder: {exc.strerror or exc}{link}") from None
    folder = given.resolve()
    mesh = next((folder / c for c in _MESH_CANDIDATES if (folder / c).is_file()), None)
    if mesh is None:
        objs = sorted((folder / "meshes").glob("*.obj")) if (folder / "meshes").is_dir() else []
        mesh = objs[0] if objs else None
    if mesh is None:
        raise ModelError(folder, "no meshes/model.obj in model folder")
    warnings = []
    mtl = mesh.with_suffix(".mtl")
    mtl = mtl if mtl.is_file() else None
    if mtl is None:
        warnings.append(f"{mesh.with_suffix('.mtl').relative_to(folder).as_posix()}: missing material file")
    texture = locate_texture(folder, mtl)
    if texture is None:
        warnings.append("texture not found (looked in materials/textures, meshes); model will be untextured")
    elif check_texture:
        try:
            check_image(texture, "texture")
        except Parcel3DError as exc:
            warnings.append(f"{texture.relative_to(folder).as_posix()}: {exc.problem}; model will be untextured")
            texture = None
    meta_path = folder / "metadata.pbtxt"
    for f in (mesh, mtl, meta_path if meta_path.is_file() else None):
        if f is not None and not is_inside(f, folder):  # a link out of the model: never read it
            raise ModelError(f, "links outside its model folder")
    if meta_path.is_file():
        meta = read_metadata(meta_path)
    else:
        warnings.append("metadata.pbtxt: missing; name from folder, no brand or category")
        meta = {"name": None, "brand": "", "category": "", "description": "", "license": "", "copyright": ""}
    return GsoModel(
        name=meta["name"] or folder.name,
        folder=folder,
        mesh=mesh,
        mtl=mtl,
        texture=texture,
        metadata=meta_path if meta_path.is_file() else None,
        brand=meta["brand"],
        category=meta["category"],
        description=meta["description"],
        source=Path(source).resolve() if source else folder,
        license=meta["license"],
        copyright=meta["copyright"],
        warnings=warnings,
    )


def _zip_model_root(extracted: Path) -> Path:
    """GSO zips are flat; some repacks nest one folder. Return the folder holding the model."""
    if is_model_folder(extracted):
        return extracted
    subdirs = [p for p in extracted.iterdir() if p.is_dir()]
    if len(subdirs) == 1 and is_model_folder(subdirs[0]):
        return subdirs[0]
    return extracted


def load_model(source: os.PathLike | str, extract_root: os.PathLike | str | None = None,
               limits: ZipLimits = ZipLimits(), check_texture: bool = True) -> GsoModel:
    """Load a model folder, or a model zip (extracted safely under ``extract_root``)."""
    source = Path(source)
    if source.suffix.lower() != ".zip":
        return load_model_folder(source, check_texture=check_texture)
    if extract_root is None:
        raise ModelError(source, "a zip needs an extraction folder")
    digest = sha256_file(source)[:12]
    target = Path(extract_root) / f"{source.stem}-{digest}"
    if not target.is_dir():  # extraction is atomic, so an existing folder is complete
        target.parent.mkdir(parents=True, exist_ok=True)
        extract_zip(source, target, limits)
    return load_model_folder(_zip_model_root(target), source=source, check_texture=check_texture)
