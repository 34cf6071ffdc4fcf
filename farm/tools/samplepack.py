"""Build the project's sample pack: GSO-layout models made from ``assets/sample_pack/products.json``.

Deterministic (same bytes every time), offline, a few seconds. Each product becomes
``<name>/{meshes/model.obj, meshes/model.mtl, materials/textures/texture.png, metadata.pbtxt,
model.config, model.sdf}``; products marked ``"zip": true`` ship as ``<name>.zip`` the way GSO
downloads arrive. The whole pack is written to a temp folder and renamed into place.
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import stat
import sys
import zipfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..paths import ASSETS_DIR
from .samplepack_geometry import build

PRODUCTS = ASSETS_DIR / "sample_pack" / "products.json"
GENERATOR_VERSION = 1
TEXTURE_SIZE = 512
_ZIP_DATE = (2023, 6, 18, 0, 0, 0)
_LICENCE = "Parcel3D factory sample pack, authored by the project (CC0-1.0)"


def pbtxt_string(text: str) -> str:
    """Quote ``text`` the way protobuf writes it: C escapes, non-ASCII as octal UTF-8 bytes."""
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch == "'":
            out.append("\\'")
        elif ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif 32 <= byte < 127:
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def metadata_pbtxt(p: dict) -> str:
    lines = [
        'model {\n  file: "model.sdf"\n}',
        f"name: {pbtxt_string(p['name'])}",
        f"description: {pbtxt_string(p['description'])}",
        "version: 1",
        'authors {\n  name: "Parcel3D factory"\n}',
        f"legal {{\n  copyright: {pbtxt_string('Parcel3D factory authors')}\n  license: {pbtxt_string('CC0-1.0')}\n}}",
    ]
    if p["brand"]:
        lines.append(f'annotations {{\n  key: "brand"\n  value: {pbtxt_string(p["brand"])}\n}}')
    digest = int(hashlib.sha256(p["name"].encode()).hexdigest()[:11], 16)
    lines.append(f'annotations {{\n  key: "gtin"\n  value: "{digest % 10**13:013d}"\n}}')
    lines.append("categories {\n" + (f"  first: {pbtxt_string(p['category'])}\n" if p["category"] else "") + "}")
    return "\n".join(lines) + "\n"


def model_config(p: dict) -> str:
    return (f"<?xml version=\"1.0\"?>\n<model>\n  <name>{p['name']}</name>\n  <version>1.0</version>\n"
            f"  <sdf version=\"1.6\">model.sdf</sdf>\n  <description>{_LICENCE}</description>\n</model>\n")


def model_sdf(p: dict) -> str:
    return (f"<?xml version=\"1.0\"?>\n<sdf version=\"1.6\">\n  <model name=\"{p['name']}\">\n    <link name=\"link\">\n"
            "      <visual name=\"visual\"><geometry><mesh><uri>meshes/model.obj</uri></mesh></geometry></visual>\n"
            "    </link>\n  </model>\n</sdf>\n")


def _font(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def texture_png(p: dict) -> bytes:
    """A printed-product texture: brand, title, a band and a barcode in each UV cell."""
    main, accent = p["colors"]
    img = Image.new("RGB", (TEXTURE_SIZE, TEXTURE_SIZE), main)
    draw = ImageDraw.Draw(img)
    rng = np.random.default_rng(int(hashlib.sha256(p["name"].encode()).hexdigest()[:8], 16))
    cells = [(c, r) for r in range(2) for c in range(3)] if p["shape"] in ("box", "pillow") else [(0, 0)]
    cw, ch = (TEXTURE_SIZE // 3, TEXTURE_SIZE // 2) if len(cells) > 1 else (TEXTURE_SIZE, TEXTURE_SIZE)
    for k, (c, r) in enumerate(cells):
        x0, y0 = c * cw, r * ch
        draw.rectangle([x0, y0 + ch * 0.62, x0 + cw, y0 + ch * 0.78], fill=accent)
        draw.text((x0 + 8, y0 + 10), p["brand"] or "GENERIC", fill=accent, font=_font(max(10, cw // 9)))
        draw.text((x0 + 8, y0 + ch * 0.35), p["title"], fill=accent, font=_font(max(9, cw // 12)))
        if k == 1 or len(cells) == 1:
            bx, by = x0 + cw * 0.55, y0 + ch * 0.82
            widths = rng.integers(1, 4, size=24)
            x = bx
            for i, w in enumerate(widths):
                if i % 2 == 0:
                    draw.rectangle([x, by, x + w - 1, by + ch * 0.12], fill="#000000")
                x += w
    if len(cells) == 1:  # wrap-around products: stripes so rotation is visible
        for i in range(0, TEXTURE_SIZE, 64):
            draw.rectangle([i, TEXTURE_SIZE * 0.85, i + 24, TEXTURE_SIZE * 0.9], fill=accent)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=False, compress_level=9)
    return buf.getvalue()


def obj_text(p: dict) -> str:
    v, f, uv, fu = build(p)
    # GSO meshes are Z-up and rest on z = 0.
    v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    if p.get("rotate_deg"):  # a scan's frame is not its box's: turned (and tilted) in the file
        v = v @ rotation_zyx(p["rotate_deg"]).T
    v[:, 2] -= v[:, 2].min()
    lines = ["# Parcel3D factory sample pack (CC0-1.0), generated by farm/samplepack.py",
             f"# Vertices: {len(v)}", f"# Faces: {len(f)}", "mtllib model.mtl"]
    lines += [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
    lines += [f"vt {a:.6f} {b:.6f}" for a, b in uv]
    lines.append("usemtl material_0")
    lines += [f"f {a + 1}/{ta + 1} {b + 1}/{tb + 1} {c + 1}/{tc + 1}" for (a, b, c), (ta, tb, tc) in zip(f, fu)]
    return "\n".join(lines) + "\n"


def rotation_zyx(degrees) -> np.ndarray:
    """(3, 3) rotation by ``[x, y, z]`` degrees about the fixed axes x, then y, then z: Rz @ Ry @ Rx."""
    ax, ay, az = np.radians(np.asarray(degrees, float))
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


MTL = "# Parcel3D factory sample pack\nnewmtl material_0\nKd 1.000000 1.000000 1.000000\nmap_Kd texture.png\n"


def product_files(p: dict) -> dict[str, bytes]:
    """Relative path -> bytes of one product in GSO layout."""
    return {
        "meshes/model.obj": obj_text(p).encode(),
        "meshes/model.mtl": MTL.encode(),
        "materials/textures/texture.png": texture_png(p),
        "metadata.pbtxt": metadata_pbtxt(p).encode(),
        "model.config": model_config(p).encode(),
        "model.sdf": model_sdf(p).encode(),
    }


def load_products(path: Path = PRODUCTS) -> list[dict]:
    from parcel3d.core.io.jsonfile import read_json_object

    return read_json_object(path, "sample pack products")["products"]


def _stamp(products_path: Path) -> dict:
    here = Path(__file__).parent
    h = hashlib.sha256(products_path.read_bytes())
    for src in ("samplepack.py", "samplepack_geometry.py"):
        h.update((here / src).read_bytes())
    return {"generator": GENERATOR_VERSION, "inputs_sha256": h.hexdigest()}


def _read_marker(path: Path) -> dict | None:
    from parcel3d.core.errors import Parcel3DError
    from parcel3d.core.io.jsonfile import read_json

    try:
        return read_json(path, "sample pack marker")
    except Parcel3DError:
        return None  # rebuilt


def build_sample_pack(out: Path, products_path: Path = PRODUCTS, force: bool = False, quiet: bool = False) -> Path:
    """Write the pack to ``out`` unless an identical one is already there."""
    out = Path(out)
    stamp = _stamp(products_path)
    marker = out / ".sample_pack.json"
    if not force and marker.is_file() and _read_marker(marker) == stamp:
        if not quiet:
            print(f"sample pack up to date: {out}", file=sys.stderr)
        return out
    products = load_products(products_path)
    tmp = out.with_name(f".{out.name}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for p in products:
        files = product_files(p)
        if p.get("zip"):
            with zipfile.ZipFile(tmp / f"{p['name']}.zip", "w", zipfile.ZIP_DEFLATED) as zf:
                for rel in sorted(files):
                    info = zipfile.ZipInfo(rel, date_time=_ZIP_DATE)
                    info.external_attr = (stat.S_IFREG | 0o644) << 16
                    info.compress_type = zipfile.ZIP_DEFLATED
                    zf.writestr(info, files[rel])
        else:
            for rel, data in files.items():
                dest = tmp / p["name"] / rel
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(data)
    (tmp / "LICENSE.txt").write_text(_LICENCE + ". Products, brands and addresses are fictional.\n")
    (tmp / ".sample_pack.json").write_text(json.dumps(stamp))
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    if not quiet:
        print(f"sample pack: {len(products)} models written to {out}", file=sys.stderr)
    return out


def expected_classes(products_path: Path = PRODUCTS) -> dict[str, str]:
    return {p["name"]: p.get("expect", "picked") for p in load_products(products_path)}
