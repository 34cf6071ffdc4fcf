"""Project-authored decal artwork: shipping labels with real barcodes, handling labels, logos.

Everything is drawn with Pillow from a seed (fictional carriers, names and addresses), so the
set is deterministic and needs no downloaded artwork. Images are RGBA PNG.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .. import layout
from . import code128
from ..io.atomic import write_bytes_atomic
from ..io.hashing import content_key
from ..assets.records import current_record, write_record

CARRIERS = ("PARCELIX", "SWIFTPOST", "NORDLINE EXPRESS", "BLUE HERON LOGISTICS", "KITEPOST", "URBANDROP")
FIRST = ("Anna", "Jonas", "Mira", "Luca", "Sofia", "Emil", "Lea", "Noah", "Ida", "Paul", "Clara", "Felix")
LAST = ("Berger", "Kowalski", "Nakamura", "Moreau", "Silva", "Jensen", "Novak", "Rossi", "Fischer", "Okafor")
STREETS = ("Lindenweg", "Harbour Road", "Rue des Lilas", "Main Street", "Via Roma", "Birkenallee", "Kastanjelaan")
CITIES = ("Springfield", "Neustadt", "Lakeside", "Port Ellis", "Millbrook", "Oakridge", "Rivertown", "Hillcrest")
FRAGILE_WORDS = ("FRAGILE", "ZERBRECHLICH", "FRÁGIL", "BREEKBAAR", "FRAGILT", "KRUCHÉ", "HAURAS", "ÖMTÅLIGT")
HANDLING = ("HANDLE WITH CARE", "THIS SIDE UP", "KEEP DRY", "DO NOT DROP")
SYLLABLES = ("ka", "lo", "mi", "tu", "ra", "ne", "vo", "zi", "pa", "ber", "xon", "lux", "tek", "ora", "fin", "del")


def _font(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def _png(img: Image.Image) -> bytes:
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=9)
    return buf.getvalue()


def draw_barcode(draw: ImageDraw.ImageDraw, xy, data: str, height: int, module_px: int = 2, gs1: bool = False):
    """Draw a Code 128 / GS1-128 symbol at ``xy`` (quiet zones included); returns its width in px."""
    x, y = xy
    for i, width in enumerate(code128.modules(data, gs1)):
        if i % 2 == 1:  # odd entries are bars
            draw.rectangle([x, y, x + width * module_px - 1, y + height], fill=(0, 0, 0, 255))
        x += width * module_px
    return x - xy[0]


def tracking_number(rng) -> str:
    """Carrier-style tracking number: 2 letters, 9 digits, a mod-10 (GS1) check digit."""
    digits = "".join(str(d) for d in rng.integers(0, 10, 9))
    return "".join(rng.choice(list("ABCDEFGHJKLMNPRSTUVWXZ"), 2)) + digits + str(code128.gs1_check_digit(digits))


def sscc(rng) -> str:
    """An 18-digit SSCC (extension, fictional company prefix, serial, check digit)."""
    body = "".join(str(d) for d in rng.integers(0, 10, 17))
    return body + str(code128.gs1_check_digit(body))


def _address(rng) -> list[str]:
    return [f"{rng.choice(FIRST)} {rng.choice(LAST)}", f"{rng.choice(STREETS)} {int(rng.integers(1, 200))}",
            f"{int(rng.integers(10000, 99999))} {rng.choice(CITIES)}"]


def shipping_label(seed: int, size=(600, 900)) -> tuple[Image.Image, dict]:
    rng = np.random.default_rng([seed, 1])
    w, h = size
    img = Image.new("RGBA", size, (255, 255, 255, 255))
    d = ImageDraw.Draw(img)
    carrier = str(rng.choice(CARRIERS))
    d.rectangle([0, 0, w - 1, h - 1], outline=(0, 0, 0, 255), width=4)
    d.rectangle([0, 0, w, 110], fill=(0, 0, 0, 255))
    d.text((24, 30), carrier, fill=(255, 255, 255, 255), font=_font(44))
    sender, recipient = _address(rng), _address(rng)
    d.text((24, 130), "FROM", fill=(0, 0, 0, 255), font=_font(20))
    for i, line in enumerate(sender):
        d.text((24, 158 + 26 * i), line, fill=(0, 0, 0, 255), font=_font(22))
    d.line([0, 250, w, 250], fill=(0, 0, 0, 255), width=3)
    d.text((24, 268), "SHIP TO", fill=(0, 0, 0, 255), font=_font(22))
    for i, line in enumerate(recipient):
        d.text((24, 300 + 44 * i), line, fill=(0, 0, 0, 255), font=_font(38))
    d.line([0, 450, w, 450], fill=(0, 0, 0, 255), width=3)
    track = tracking_number(rng)
    d.text((24, 468), f"TRACKING #  {track}", fill=(0, 0, 0, 255), font=_font(26))
    draw_barcode(d, (30, 510), track, 120, module_px=3)
    unit = sscc(rng)
    d.text((24, 660), f"(00) {unit}", fill=(0, 0, 0, 255), font=_font(24))
    draw_barcode(d, (30, 700), "00" + unit, 150, module_px=2, gs1=True)
    return img, {"kind": "shipping", "carrier": carrier, "tracking": track, "sscc": unit,
                 "sender": sender, "recipient": recipient}


def _glass(d, cx, cy, s, colour):
    d.polygon([(cx - s, cy - s), (cx + s, cy - s), (cx + s * 0.6, cy), (cx - s * 0.6, cy)], fill=colour)
    d.rectangle([cx - s * 0.08, cy, cx + s * 0.08, cy + s * 0.9], fill=colour)
    d.rectangle([cx - s * 0.5, cy + s * 0.9, cx + s * 0.5, cy + s], fill=colour)
    d.line([(cx - s * 0.2, cy - s), (cx + s * 0.1, cy - s * 0.5), (cx - s * 0.1, cy - s * 0.3)], fill=(255, 255, 255, 255),
           width=max(2, int(s * 0.08)))  # the crack


def _umbrella(d, cx, cy, s, colour):
    d.pieslice([cx - s, cy - s, cx + s, cy + s], 180, 360, fill=colour)
    d.rectangle([cx - s * 0.06, cy, cx + s * 0.06, cy + s * 0.9], fill=colour)
    d.arc([cx, cy + s * 0.7, cx + s * 0.4, cy + s * 1.1], 0, 180, fill=colour, width=max(2, int(s * 0.1)))


def _arrows(d, cx, cy, s, colour):
    for dx in (-s * 0.5, s * 0.5):
        d.polygon([(cx + dx, cy - s), (cx + dx - s * 0.35, cy - s * 0.4), (cx + dx + s * 0.35, cy - s * 0.4)], fill=colour)
        d.rectangle([cx + dx - s * 0.12, cy - s * 0.4, cx + dx + s * 0.12, cy + s * 0.6], fill=colour)
    d.rectangle([cx - s, cy + s * 0.75, cx + s, cy + s * 0.9], fill=colour)


ICONS = {"glass": _glass, "umbrella": _umbrella, "this_side_up": _arrows}


def fragile_label(seed: int, size=(600, 400)) -> tuple[Image.Image, dict]:
    rng = np.random.default_rng([seed, 2])
    w, h = size
    red = (200, 20, 30, 255)
    img = Image.new("RGBA", size, (255, 255, 255, 255) if rng.uniform() < 0.6 else (255, 214, 0, 255))
    d = ImageDraw.Draw(img)
    d.rectangle([6, 6, w - 7, h - 7], outline=red, width=10)
    icon = str(rng.choice(sorted(ICONS)))
    ICONS[icon](d, 130, 180, 90, red)
    word = str(rng.choice(FRAGILE_WORDS))
    d.text((250, 120), word, fill=red, font=_font(60 if len(word) < 9 else 44))
    note = str(rng.choice(HANDLING))
    d.text((250, 220), note, fill=(30, 30, 30, 255), font=_font(28))
    return img, {"kind": "fragile", "icon": icon, "word": word, "note": note}


def logo(seed: int, size=(512, 256)) -> tuple[Image.Image, dict]:
    rng = np.random.default_rng([seed, 3])
    w, h = size
    img = Image.new("RGBA", size, (0, 0, 0, 0))  # transparent: printed straight onto the board
    d = ImageDraw.Draw(img)
    colour = tuple(int(c) for c in rng.integers(0, 200, 3)) + (255,)
    shape = str(rng.choice(["circle", "square", "triangle", "diamond", "ring"]))
    box = [16, 48, 176, 208]
    if shape == "circle":
        d.ellipse(box, fill=colour)
    elif shape == "ring":
        d.ellipse(box, outline=colour, width=22)
    elif shape == "square":
        d.rounded_rectangle(box, radius=24, fill=colour)
    elif shape == "triangle":
        d.polygon([(96, 48), (176, 208), (16, 208)], fill=colour)
    else:
        d.polygon([(96, 48), (176, 128), (96, 208), (16, 128)], fill=colour)
    word = "".join(rng.choice(SYLLABLES, int(rng.integers(2, 4)))).capitalize()
    d.text((196, 90), word, fill=colour, font=_font(64))
    return img, {"kind": "logo", "shape": shape, "word": word, "colour": list(colour[:3])}


#: Bump when the artwork's pixels change for the same seed and counts.
LABELS_STAGE = 2


def label_set_key(seed: int, counts: dict) -> str:
    return content_key({"stage": LABELS_STAGE, "seed": seed, "counts": counts})


#: Artwork per label set: shipping labels, fragile labels, logos.
SET_COUNTS = {"shipping": 30, "fragile": 16, "logos": 50}


def label_set_is_current(out: Path, seed: int, shipping: int = SET_COUNTS["shipping"],
                         fragile: int = SET_COUNTS["fragile"], logos: int = SET_COUNTS["logos"]) -> bool:
    key = label_set_key(seed, {"shipping": shipping, "fragile": fragile, "logos": logos})
    return current_record(Path(out) / layout.LABELS_INDEX, key) is not None


def write_label_set(out: Path, seed: int, shipping: int = SET_COUNTS["shipping"], fragile: int = SET_COUNTS["fragile"],
                    logos: int = SET_COUNTS["logos"]) -> dict:
    """``out/{shipping,fragile,logos}/NNN.png`` plus ``out/labels.json`` (the stage record, written
    last); a set whose record has this key and intact files is kept as it is."""
    out = Path(out)
    index_path = out / layout.LABELS_INDEX
    counts = {"shipping": shipping, "fragile": fragile, "logos": logos}
    key = label_set_key(seed, counts)
    done = current_record(index_path, key)
    if done is not None:
        return done
    items = []
    for kind, count, make in (("shipping", shipping, shipping_label), ("fragile", fragile, fragile_label),
                              ("logos", logos, logo)):
        for i in range(count):
            img, info = make(seed * 1000 + i)
            path = out / kind / f"{i:03d}.png"
            write_bytes_atomic(path, _png(img))
            items.append({**info, "file": f"{kind}/{i:03d}.png", "size": list(img.size)})
    record = {"key": key, "seed": seed, "counts": counts, "items": items}
    return write_record(index_path, record, [item["file"] for item in items])
