"""Geometry of the authored environment-map rooms: boxes with shared materials, built in world space,
and the furniture the room kinds are made of (shelves, pallets, desks, doors, windows, lamps...)."""

from __future__ import annotations

import math

import bpy
import numpy as np

from .envmap_materials import FLOORS_PAVING, make_material
from .mesh import new_mesh

_QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
_TRIS = np.array([t for a, b, c, d in _QUADS for t in ((a, b, c), (a, c, d))])
_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


# --- geometry ---------------------------------------------------------------------------------------------------------

class Room:
    """Boxes with shared materials, built in world space (object coordinates = world metres)."""

    def __init__(self, recipe: dict):
        self.recipe = recipe
        self.rng = np.random.default_rng(int(recipe["seed"]))
        self.materials: dict[str, bpy.types.Material] = {}
        self.count = 0

    def mat(self, key: str, **spec) -> bpy.types.Material:
        if key not in self.materials:
            self.materials[key] = make_material(key, spec)
        return self.materials[key]

    def box(self, centre, size, mat, tint=(1, 1, 1), yaw: float = 0.0, camera_only: bool = False):
        v = _SIGNS * np.asarray(size, float) / 2
        if yaw:
            c, s = math.cos(yaw), math.sin(yaw)
            v = v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        v = v + np.asarray(centre, float)
        self.count += 1
        ob = bpy.data.objects.new(f"b{self.count}", new_mesh(f"b{self.count}", v, _TRIS))
        ob.data.materials.append(mat)
        ob.color = (*[float(t) for t in tint], 1.0)
        if camera_only:  # seen in the panorama, lights nothing (the sun disc)
            for ray in ("visible_diffuse", "visible_glossy", "visible_transmission", "visible_volume_scatter",
                        "visible_shadow"):
                setattr(ob, ray, False)
        bpy.context.scene.collection.objects.link(ob)
        return ob

    def u(self, lo, hi):
        return float(self.rng.uniform(lo, hi))

    def tint(self, spread=0.15):
        return tuple(float(v) for v in 1.0 + self.rng.uniform(-spread, spread, 3))


def shell(r: Room, ceiling: str = "plain") -> None:
    """Floor, walls with skirting, ceiling of the room's size."""
    sx, sy, sz = r.recipe["size"]
    t = 0.2
    floor = r.recipe["floor"]
    floors = {"concrete": dict(kind="concrete", color=(0.52, 0.52, 0.5), color2=(0.34, 0.34, 0.34), noise_scale=1.2,
                               rough=0.6, fine=0.25, fine_scale=90.0),
              "carpet": dict(kind="carpet", color=(0.3, 0.33, 0.42), color2=(0.2, 0.22, 0.28), mortar=(0.17, 0.18, 0.22),
                             fine=0.35, fine_scale=120.0),
              "tiles": dict(kind="tiles", color=(0.8, 0.78, 0.74), color2=(0.3, 0.32, 0.36), mortar=(0.5, 0.49, 0.46),
                            rough=0.35, fine=0.12, fine_scale=60.0),
              "planks": dict(kind="planks", color=(0.54, 0.35, 0.2), color2=(0.42, 0.27, 0.15), mortar=(0.1, 0.07, 0.04),
                             rough=0.45, fine=0.15, fine_scale=50.0),
              "paving": FLOORS_PAVING}
    r.box((0, 0, -t / 2), (sx + 2 * t, sy + 2 * t, t), r.mat("floor", **floors[floor]))
    wall = r.mat("wall", kind="plain", color=r.recipe["wall"], plane="wall", noise_scale=2.0, noise=0.1)
    for c, s in [((0, sy / 2 + t / 2, sz / 2), (sx, t, sz)), ((0, -sy / 2 - t / 2, sz / 2), (sx, t, sz)),
                 ((sx / 2 + t / 2, 0, sz / 2), (t, sy, sz)), ((-sx / 2 - t / 2, 0, sz / 2), (t, sy, sz))]:
        r.box(c, s, wall)
    skirting = r.mat("skirting", kind="plain", color=(0.2, 0.19, 0.18), rough=0.4)
    for c, s in [((0, sy / 2 - 0.01, 0.05), (sx, 0.02, 0.1)), ((0, -sy / 2 + 0.01, 0.05), (sx, 0.02, 0.1)),
                 ((sx / 2 - 0.01, 0, 0.05), (0.02, sy, 0.1)), ((-sx / 2 + 0.01, 0, 0.05), (0.02, sy, 0.1))]:
        r.box(c, s, skirting)
    ceil = dict(kind="ceiling", color=(0.88, 0.88, 0.86), color2=(0.84, 0.84, 0.83), mortar=(0.5, 0.5, 0.5)) \
        if ceiling == "tiles" else dict(kind="plain", color=r.recipe["wall"], noise=0.04)
    r.box((0, 0, sz + t / 2), (sx, sy, t), r.mat("ceiling", **ceil))


def lamps(r: Room, width=1.2, depth=0.3, rows=(0.0,)) -> None:
    sx, sy, sz = r.recipe["size"]
    count, strength = r.recipe["lights"]
    warm = r.recipe["warm"]
    colour = (1.0, 0.95 * warm ** -0.5, 0.85 * warm ** -1.5)
    light = r.mat("lamp", kind="light", color=colour, strength=strength)
    housing = r.mat("housing", kind="plain", color=(0.75, 0.75, 0.75), metal=0.6, rough=0.3)
    for row in rows:
        for i in range(count):
            x = (i + 0.5) / count * sx - sx / 2
            r.box((x, row * sy, sz - 0.04), (width + 0.1, depth + 0.1, 0.06), housing)
            r.box((x, row * sy, sz - 0.075), (width, depth, 0.01), light)


def window(r: Room, wall_y: float, x: float, width: float, z0: float, height: float, panes=(3, 2)) -> None:
    """A window in the wall at y = wall_y: emissive view, frame and mullions, sill."""
    time = r.recipe["time"]
    strength = {"day": 6.0, "evening": 1.2, "night": 0.8}[time]
    view = r.mat(f"window_{time}", kind="window", time="day" if time == "day" else "night", strength=strength,
                 z_range=(z0, z0 + height))
    side = math.copysign(1, wall_y)
    r.box((x, wall_y - side * 0.005, z0 + height / 2), (width, 0.01, height), view)
    frame = r.mat("frame", kind="plain", color=(0.92, 0.92, 0.9), rough=0.4)
    bar = 0.05
    y = wall_y - side * 0.03
    for i in range(panes[0] + 1):
        r.box((x - width / 2 + i * width / panes[0], y, z0 + height / 2), (bar, 0.06, height + bar), frame)
    for j in range(panes[1] + 1):
        r.box((x, y, z0 + j * height / panes[1]), (width + bar, 0.06, bar), frame)
    r.box((x, wall_y - side * 0.1, z0 - 0.03), (width + 0.2, 0.22, 0.05), frame)


def door(r: Room, wall_y: float, x: float, colour=(0.45, 0.3, 0.2), width=0.95, height=2.05) -> None:
    side = math.copysign(1, wall_y)
    wood = r.mat(f"door{colour}", kind="grain", color=colour, color2=tuple(np.array(colour) * 0.75), rough=0.5)
    frame = r.mat("doorframe", kind="plain", color=(0.85, 0.84, 0.8), rough=0.4)
    r.box((x, wall_y - side * 0.03, height / 2), (width, 0.05, height), wood)
    for dx in (-1, 1):
        r.box((x + dx * (width / 2 + 0.04), wall_y - side * 0.04, height / 2 + 0.02), (0.08, 0.07, height + 0.08), frame)
    r.box((x, wall_y - side * 0.04, height + 0.06), (width + 0.16, 0.07, 0.08), frame)
    r.box((x + width * 0.38, wall_y - side * 0.08, 1.0), (0.12, 0.04, 0.03),
          r.mat("steel", kind="plain", color=(0.8, 0.8, 0.82), metal=1.0, rough=0.25))


def picture(r: Room, wall_y: float, x: float, z: float, w: float, h: float) -> None:
    side = math.copysign(1, wall_y)
    r.box((x, wall_y - side * 0.015, z), (w + 0.06, 0.03, h + 0.06), r.mat("picframe", kind="plain", color=(0.1, 0.09, 0.08)))
    art = r.mat(f"art{r.count % 5}", kind="art", color=tuple(r.rng.uniform(0.2, 0.9, 3)), noise_scale=r.u(2, 8))
    r.box((x, wall_y - side * 0.032, z), (w, 0.005, h), art)


def cartons(r: Room, x0, x1, y0, y1, z, max_h, fill=0.85) -> None:
    """Cardboard boxes of varied sizes packed along x on a shelf or pallet."""
    carton = r.mat("carton", kind="plain", color=(0.62, 0.45, 0.28), noise_scale=6.0, noise=0.12, rough=0.85)
    label = r.mat("label", kind="plain", color=(0.92, 0.92, 0.9), rough=0.6)
    x = x0
    while x < x1 - 0.15:
        w = min(r.u(0.25, 0.7), x1 - x)
        d = (y1 - y0) * r.u(0.7, 0.98)
        h = min(max_h, r.u(0.2, 0.6))
        if r.rng.random() < fill:
            yc = (y0 + y1) / 2
            grey = r.rng.random() < 0.15
            tint = (0.55, 0.55, 0.55) if grey else r.tint(0.18)
            r.box((x + w / 2, yc, z + h / 2), (w * 0.96, d, h), carton, tint=tint)
            if r.rng.random() < 0.5:  # a shipping label on the aisle side
                face = y0 if abs(y0) < abs(y1) else y1
                r.box((x + w / 2, face + math.copysign(0.003, -face), z + h * 0.55), (min(0.15, w * 0.5), 0.004, 0.1), label)
            if h < max_h - 0.3 and r.rng.random() < 0.5:  # stacked
                h2 = min(max_h - h, r.u(0.15, 0.4))
                r.box((x + w / 2, yc, z + h + h2 / 2), (w * 0.8, d * 0.85, h2), carton, tint=r.tint(0.18))
        x += w


def rack(r: Room, y_centre: float, depth: float, x0: float, x1: float, levels=(0.1, 1.4, 2.7, 4.0)) -> None:
    """Pallet racking: blue uprights, orange beams, stock on every level."""
    upright = r.mat("upright", kind="plain", color=(0.1, 0.25, 0.6), metal=0.4, rough=0.4)
    beam = r.mat("beam", kind="plain", color=(0.9, 0.4, 0.05), metal=0.3, rough=0.45)
    deck = r.mat("deck", kind="grain", color=(0.6, 0.48, 0.32), color2=(0.5, 0.38, 0.24))
    bay = 2.7
    n = max(1, int((x1 - x0) // bay))
    top = levels[-1] + 1.0
    for i in range(n + 1):
        x = x0 + i * bay
        for dy in (-depth / 2, depth / 2):
            r.box((x, y_centre + dy, top / 2), (0.08, 0.08, top), upright)
    for i in range(n):
        xa = x0 + i * bay
        for z in levels:
            for dy in (-depth / 2, depth / 2):
                r.box((xa + bay / 2, y_centre + dy, z), (bay, 0.06, 0.12), beam)
            r.box((xa + bay / 2, y_centre, z + 0.07), (bay - 0.1, depth, 0.02), deck)
            if r.rng.random() < 0.9:
                cartons(r, xa + 0.08, xa + bay - 0.08, y_centre - depth / 2 + 0.05, y_centre + depth / 2 - 0.05,
                         z + 0.08, min(1.1, 1.2))


def pallet(r: Room, x, y, yaw=0.0, load=True) -> None:
    wood = r.mat("pallet", kind="grain", color=(0.66, 0.53, 0.36), color2=(0.55, 0.43, 0.28))
    c, s = math.cos(yaw), math.sin(yaw)
    for k in (-1, 0, 1):  # three runners under the deck
        r.box((x - k * 0.45 * s, y + k * 0.45 * c, 0.05), (1.2, 0.1, 0.1), wood, yaw=yaw)
    r.box((x, y, 0.12), (1.2, 1.0, 0.03), wood, yaw=yaw, tint=r.tint(0.08))
    if load:
        wrap = r.mat("wrap", kind="plain", color=(0.7, 0.72, 0.75), rough=0.25, noise=0.2, noise_scale=9.0)
        h = r.u(0.5, 1.4)
        r.box((x, y, 0.135 + h / 2), (1.15, 0.95, h), wrap if r.rng.random() < 0.5 else r.mat(
            "carton", kind="plain", color=(0.62, 0.45, 0.28)), yaw=yaw, tint=r.tint(0.12))


def floor_lines(r: Room, ys, x0, x1, colour=(0.85, 0.65, 0.05)) -> None:
    paint = r.mat(f"paint{colour}", kind="plain", color=colour, rough=0.5, noise=0.15, noise_scale=8.0)
    for y in ys:
        r.box(((x0 + x1) / 2, y, 0.001), (x1 - x0, 0.1, 0.002), paint)


def desk(r: Room, x, y, yaw=0.0) -> None:
    top = r.mat("desktop", kind="grain", color=(0.78, 0.7, 0.58), color2=(0.7, 0.6, 0.48), rough=0.4)
    leg = r.mat("steel", kind="plain", color=(0.8, 0.8, 0.82), metal=1.0, rough=0.25)
    r.box((x, y, 0.73), (1.6, 0.8, 0.03), top, yaw=yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    for dx, dy in ((-0.75, -0.35), (0.75, -0.35), (-0.75, 0.35), (0.75, 0.35)):
        r.box((x + dx * c - dy * s, y + dx * s + dy * c, 0.36), (0.04, 0.04, 0.72), leg)
    screen = r.mat(f"screen_{r.recipe['time']}", kind="plain", color=(0.03, 0.03, 0.04), rough=0.2, glow=1.5,
                   glow_color=(0.4, 0.55, 0.8))
    r.box((x - 0.3 * s, y + 0.3 * c, 0.98), (0.6, 0.03, 0.36), screen, yaw=yaw)
    chair = r.mat("chair", kind="plain", color=(0.12, 0.12, 0.14), rough=0.7)
    cx, cy = x + 0.6 * s, y - 0.6 * c
    r.box((cx, cy, 0.46), (0.5, 0.5, 0.08), chair, yaw=yaw, tint=r.tint(0.3))
    r.box((cx + 0.25 * s, cy - 0.25 * c, 0.75), (0.48, 0.06, 0.55), chair, yaw=yaw)
    r.box((cx, cy, 0.23), (0.06, 0.06, 0.42), leg)


def bookshelf(r: Room, x, y_wall, width=1.6, height=2.0, depth=0.35) -> None:
    side = math.copysign(1, y_wall)
    y = y_wall - side * depth / 2
    wood = r.mat("shelfwood", kind="grain", color=(0.35, 0.22, 0.12), color2=(0.28, 0.17, 0.09))
    for dx in (-width / 2, width / 2):
        r.box((x + dx, y, height / 2), (0.03, depth, height), wood)
    books = r.mat("book", kind="plain", color=(0.8, 0.8, 0.8), rough=0.6)
    for k in range(5):
        z = 0.05 + k * (height - 0.1) / 5
        r.box((x, y, z), (width, depth, 0.025), wood)
        bx = x - width / 2 + 0.03
        while bx < x + width / 2 - 0.06:
            t = r.u(0.025, 0.06)
            h = (height - 0.1) / 5 * r.u(0.6, 0.9)
            if r.rng.random() < 0.88:
                colour = r.rng.choice([(0.6, 0.1, 0.1), (0.1, 0.25, 0.5), (0.15, 0.4, 0.2), (0.8, 0.7, 0.5),
                                       (0.2, 0.2, 0.2), (0.9, 0.9, 0.85), (0.7, 0.45, 0.1)])
                r.box((bx + t / 2, y + side * 0.02, z + 0.0125 + h / 2), (t, depth * 0.8, h), books,
                      tint=tuple(np.array(colour) * r.u(0.8, 1.2)))
            bx += t + 0.002


def plant(r: Room, x, y, size=1.0) -> None:
    pot = r.mat("pot", kind="plain", color=(0.55, 0.3, 0.2), rough=0.6)
    leaves = r.mat("leaves", kind="plain", color=(0.12, 0.35, 0.1), noise=0.5, noise_scale=20.0, rough=0.6)
    r.box((x, y, 0.2 * size), (0.35 * size, 0.35 * size, 0.4 * size), pot)
    for k in range(7):
        a = k / 7 * 2 * math.pi
        r.box((x + 0.15 * size * math.cos(a), y + 0.15 * size * math.sin(a), (0.55 + 0.3 * (k % 3) / 2) * size),
              (0.25 * size, 0.25 * size, 0.35 * size), leaves, yaw=a, tint=r.tint(0.25))


def sofa(r: Room, x, y, yaw=0.0) -> None:
    fabric = r.mat("fabric", kind="plain", color=(0.35, 0.4, 0.5), noise=0.15, noise_scale=40.0, rough=0.9)
    tint = r.tint(0.3)
    c, s = math.cos(yaw), math.sin(yaw)
    r.box((x, y, 0.22), (2.0, 0.9, 0.4), fabric, yaw=yaw, tint=tint)
    r.box((x + 0.4 * s, y - 0.4 * c, 0.6), (2.0, 0.2, 0.6), fabric, yaw=yaw, tint=tint)
    for dx in (-1, 1):
        r.box((x + dx * 0.95 * c, y + dx * 0.95 * s, 0.45), (0.15, 0.9, 0.5), fabric, yaw=yaw, tint=tint)
