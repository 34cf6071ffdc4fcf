"""Pictures for people: rendered scenes with their projected 3D boxes, and contact sheets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from .. import layout
from ..geometry.cuboid_frame import CUBOID_EDGES

# front face (x = +L/2 side: corners 1, 2, 5, 6) drawn in a second colour so orientation shows
_FRONT = {(1, 2), (5, 6), (1, 5), (2, 6)}


def draw_box(image: Image.Image, keypoints: list[float], tight=None, width: int = 2) -> Image.Image:
    """Draw the 12 edges of a projected cuboid (Omni3D corner order) and the tight 2D box."""
    img = image.convert("RGB")
    draw = ImageDraw.Draw(img)
    uv = np.asarray(keypoints, float).reshape(8, 3)[:, :2]
    if tight and tight[0] >= 0:
        draw.rectangle(tight, outline=(255, 255, 255), width=1)
    for a, b in CUBOID_EDGES:
        colour = (255, 60, 60) if (a, b) in _FRONT else (60, 220, 255)
        draw.line([tuple(uv[a]), tuple(uv[b])], fill=colour, width=width)
    return img


def annotated_scene(scene_folder: Path, record: dict) -> Image.Image:
    """The scene's rgb.png with its boxes drawn; Parcel3DError naming the file when it is unreadable."""
    from ..errors import Parcel3DError
    from ..io.safeio import open_regular, picture_problem

    path = Path(scene_folder) / layout.RGB
    with open_regular(path, what="image") as fh:
        try:
            img = Image.open(fh)
            img.load()
        except (OSError, ValueError, Image.DecompressionBombError) as exc:
            raise Parcel3DError(path, picture_problem(exc)) from None
    for ann in record["annotations"]:
        img = draw_box(img, ann["keypoints"], ann["bbox2D_tight"])
    return img


def contact_sheet(images: list[Image.Image], columns: int = 3, cell_width: int = 360,
                  labels: list[str] | None = None) -> Image.Image:
    """Images in a grid, each scaled to ``cell_width``, with optional captions."""
    if not images:
        raise ValueError("contact sheet needs at least one image")
    cells = []
    for im in images:
        h = round(im.height * cell_width / im.width)
        cells.append(im.convert("RGB").resize((cell_width, h), Image.LANCZOS))
    cell_h = max(c.height for c in cells) + (16 if labels else 0)
    rows = (len(cells) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * cell_width, rows * cell_h), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for i, c in enumerate(cells):
        x, y = (i % columns) * cell_width, (i // columns) * cell_h
        sheet.paste(c, (x, y))
        if labels:
            draw.text((x + 4, y + c.height + 2), labels[i][:60], fill=(230, 230, 230))
    return sheet
