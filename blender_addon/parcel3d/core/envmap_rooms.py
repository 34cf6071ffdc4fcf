"""The authored environment maps' rooms (pure data; :mod:`parcel3d.bl.envmaps` builds and renders them)."""

ROOMS = {
    # size (x, y, z) m, wall and floor colours, light panels (count, strength), window (strength or 0)
    "warehouse_aisle": dict(size=(30, 6, 9), wall=(0.55, 0.55, 0.58), floor=(0.35, 0.35, 0.36), lights=(6, 25.0),
                            window=0.0, shelves=True, warm=0.9),
    "office": dict(size=(10, 8, 3), wall=(0.85, 0.85, 0.82), floor=(0.45, 0.38, 0.3), lights=(4, 12.0),
                   window=8.0, shelves=False, warm=1.0),
    "hallway": dict(size=(18, 2.5, 2.8), wall=(0.8, 0.78, 0.7), floor=(0.3, 0.25, 0.22), lights=(5, 10.0),
                    window=0.0, shelves=False, warm=1.1),
    "loading_dock": dict(size=(20, 14, 7), wall=(0.5, 0.5, 0.5), floor=(0.42, 0.42, 0.4), lights=(4, 18.0),
                         window=25.0, shelves=True, warm=0.85),
    "doorstep": dict(size=(8, 6, 3.5), wall=(0.75, 0.65, 0.55), floor=(0.5, 0.48, 0.44), lights=(1, 6.0),
                     window=40.0, shelves=False, warm=1.0),
    "living_room": dict(size=(7, 6, 2.7), wall=(0.9, 0.86, 0.78), floor=(0.5, 0.35, 0.22), lights=(2, 8.0),
                        window=15.0, shelves=False, warm=1.15),
}
