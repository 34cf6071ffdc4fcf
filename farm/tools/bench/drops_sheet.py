"""``farm bench drops --sheet PATH``: a picture of every preset's results on the same boxes.

Rows are presets, columns sample-pack boxes (the smallest variant of the first models). Each box is
turned so the face its damage was made on points up (a drop: its impact side; a sequence: its first
hit's face; a puncture: the torn face) and rendered small with Cycles; the label gives the volume
ratio, that face and, for a sequence, its number of hits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from parcel3d.core import layout
from parcel3d.core.io.jsonfile import read_json_object

TILE = (256, 192)
LABEL_W = 150


def _shown_face(record: dict) -> str:
    if record.get("punctures"):
        return record["punctures"][0]["face"]
    params = (record.get("hits") or [record])[0]["params"]
    return params.get("face") or record["impact"]["face"]


def _render_tile(job: tuple[str, str]) -> str:
    """Render ``folder``'s damaged model with its damaged face up into ``png``; returns ``png``."""
    from scipy.spatial.transform import Rotation

    from parcel3d.bl.damage import render_preview
    from parcel3d.core.damage.mechanisms import face_normal
    from parcel3d.core.io.objio import read_obj

    folder, png = job
    record = read_json_object(Path(folder) / layout.DAMAGE_RECORD, "damage record")
    obj = read_obj(Path(folder) / "model.obj")
    obb = np.asarray(record["obb"]["transform"], float)
    local = (obj.vertices - obb[:3, 3]) @ obb[:3, :3]  # the box frame
    up, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [face_normal(_shown_face(record))])
    render_preview(local @ up.as_matrix().T, obj.faces, png, size=TILE, colors=board_colors(local, record))
    return png


#: The preview's board, and a hole's inside seen through it (linear RGB).
BOARD_RGB = (0.55, 0.38, 0.2)
HOLE_RGB = (0.02, 0.015, 0.01)


def board_colors(local: np.ndarray, record: dict) -> np.ndarray | None:
    """(n, 3) per-vertex colours of a damaged model in its box frame: its water stains and scuffs
    (as the scene texture paints them, at vertex resolution) and its holes' dark insides; None when
    it has neither (the plain board)."""
    from parcel3d.core.damage.mechanisms import face_normal
    from parcel3d.core.damage.surface import SCUFF_PALE_RGB, marks_at
    from parcel3d.core.look.surface_texture import nearest_face

    marks, holes = record.get("surface") or [], record.get("punctures") or []
    if not marks and not holes:
        return None
    from parcel3d.core.damage.puncture import ellipse_coordinates

    extents = np.asarray(record["extents_m"], float)
    darken, pale = marks_at(local, nearest_face(local, extents), marks)
    pale_linear = np.asarray(SCUFF_PALE_RGB) ** 2.2  # a texture colour (sRGB), here mixed in linear RGB
    colors = np.asarray(BOARD_RGB) * darken[:, None] * (1 - pale[:, None]) + pale_linear * pale[:, None]
    for hole in holes:  # near its centre and half the pocket's depth below the board around: the hole's inside
        axis = "xyz".index(hole["face"][1])
        n = face_normal(hole["face"])
        sunk = -((local - np.asarray(hole["point_box_m"])) @ n)
        # in the outline's own units (a tine's slot is longer), and within the torn face's edges
        across = np.linalg.norm(ellipse_coordinates(local, hole["face"], hole["point_box_m"], hole["radius_m"],
                                                    hole["aspect"], np.radians(hole["angle_deg"])), axis=1)
        others = [a for a in range(3) if a != axis]
        on_face = (np.abs(local[:, others]) < extents[others] / 2 - 0.002).all(axis=1)
        # the pocket follows the board where the dent moved it (a centimetre or two off the asked point)
        ring = on_face & (across > 2.5) & (across < 4.0) & (sunk < extents[axis] / 2)  # the dented board around it
        level = float(np.median(sunk[ring])) if ring.any() else 0.0
        pocket = (sunk > level + 0.6 * hole["depth_m"]) & (sunk < level + 1.5 * hole["depth_m"])
        colors[on_face & (across < 3.0) & pocket] = HOLE_RGB
    return colors


def write_sheet(results: Path, items: list[dict], presets: list[str], dest: Path, columns: int = 4,
                workers: int = 2) -> Path:
    """The sheet of ``presets`` (rows) on ``columns`` of ``items`` (one per model), from the bench's
    ``results/<preset>/`` folders, as a JPEG at ``dest``."""
    from PIL import Image, ImageDraw

    from parcel3d.core.damage.steps import item_folder

    from ...progress import parallel_map

    chosen, seen = [], set()
    for item in items:
        if item["model"] not in seen and len(chosen) < columns:
            chosen.append(item)
            seen.add(item["model"])
    tiles = Path(dest).parent / f".{Path(dest).stem}_tiles"
    tiles.mkdir(parents=True, exist_ok=True)
    jobs = {}
    for row, name in enumerate(presets):
        for col, item in enumerate(chosen):
            folder = item_folder(Path(results) / name, item)
            if (folder / layout.DAMAGE_RECORD).is_file():
                jobs[(row, col)] = (str(folder), str(tiles / f"{row:02d}_{col:02d}.png"))
    done = {job[1]: err for job, _, err in parallel_map(_render_tile, list(jobs.values()), workers=workers,
                                                           desc="sheet")}
    w, h = TILE
    sheet = Image.new("RGB", (LABEL_W + w * len(chosen), 24 + h * len(presets)), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for col, item in enumerate(chosen):
        draw.text((LABEL_W + col * w + 6, 6), item["model"][:34], fill=(220, 220, 220))
    for row, name in enumerate(presets):
        draw.text((6, 24 + row * h + h // 2 - 6), name, fill=(235, 235, 235))
        for col in range(len(chosen)):
            job = jobs.get((row, col))
            x, y = LABEL_W + col * w, 24 + row * h
            if job is None or done.get(job[1]) is not None:
                draw.text((x + 8, y + h // 2), "failed" if job is None else "render failed", fill=(230, 90, 90))
                continue
            with Image.open(job[1]) as tile:
                sheet.paste(tile.convert("RGB"), (x, y))
            record = read_json_object(Path(job[0]) / layout.DAMAGE_RECORD, "damage record")
            label = f"{record['volume_ratio']:.2f}  {_shown_face(record)}"
            if record.get("hits"):
                label += f"  {len(record['hits'])} hits"
            if record.get("punctures"):
                label += "  torn"
            kinds = sorted({m["kind"] for m in record.get("surface") or []})
            if kinds:
                label += "  " + ", ".join(kinds)
            draw.text((x + 6, y + h - 16), label, fill=(255, 255, 255))
    Path(dest).parent.mkdir(parents=True, exist_ok=True)
    sheet.save(dest, quality=85)
    for png in tiles.glob("*.png"):
        png.unlink()
    tiles.rmdir()
    return Path(dest)
