"""The authored environment maps' recipes (pure data; :mod:`parcel3d.bl.envmaps` builds and renders them).

Each map is a room kind (the builder's layout: warehouse aisle, office, hallway, loading dock,
doorstep, living room) with a size, a time of day and a furniture seed; a map's recipe (this dict,
the render size and samples, the builder's code) is the key ``farm envmaps`` skips a map by.
The first six keep the names of the project's first six maps, so an old folder is re-rendered
in place.
"""

#: map name -> recipe. size (x, y, z) metres around the camera (at parcel height, 0.5 m);
#: ``time``: day (windows and doors bright, lamps normal) or night/evening (dark outside, lamps on);
#: ``lights``: ceiling lamps (count along x, strength); ``seed``: furniture, stock and colours.
ROOMS = {
    "warehouse_aisle": dict(kind="warehouse_aisle", size=(26, 7, 8), time="day", lights=(6, 30.0), seed=1,
                            floor="concrete", wall=(0.62, 0.62, 0.64), warm=0.95),
    "warehouse_aisle_night": dict(kind="warehouse_aisle", size=(22, 6, 7), time="night", lights=(4, 22.0), seed=2,
                                  floor="concrete", wall=(0.5, 0.52, 0.56), warm=0.85),
    "office": dict(kind="office", size=(11, 8, 3.0), time="day", lights=(4, 9.0), seed=3,
                   floor="carpet", wall=(0.86, 0.86, 0.83), warm=1.0),
    "office_night": dict(kind="office", size=(9, 7, 2.9), time="night", lights=(3, 11.0), seed=4,
                         floor="carpet", wall=(0.8, 0.82, 0.85), warm=1.05),
    "hallway": dict(kind="hallway", size=(18, 2.6, 2.8), time="day", lights=(5, 8.0), seed=5,
                    floor="tiles", wall=(0.82, 0.8, 0.72), warm=1.1),
    "hallway_night": dict(kind="hallway", size=(15, 2.4, 2.7), time="night", lights=(4, 6.0), seed=6,
                          floor="tiles", wall=(0.7, 0.76, 0.74), warm=1.2),
    "loading_dock": dict(kind="loading_dock", size=(20, 14, 7), time="day", lights=(4, 18.0), seed=7,
                         floor="concrete", wall=(0.55, 0.56, 0.56), warm=0.9),
    "loading_dock_night": dict(kind="loading_dock", size=(18, 12, 6.5), time="night", lights=(4, 24.0), seed=8,
                               floor="concrete", wall=(0.6, 0.58, 0.52), warm=0.8),
    "doorstep": dict(kind="doorstep", size=(12, 10, 0), time="day", lights=(1, 4.0), seed=9,
                     floor="paving", wall=(0.62, 0.3, 0.22), warm=1.0),
    "doorstep_evening": dict(kind="doorstep", size=(12, 10, 0), time="evening", lights=(1, 12.0), seed=10,
                             floor="paving", wall=(0.75, 0.7, 0.6), warm=1.2),
    "living_room": dict(kind="living_room", size=(7, 6, 2.7), time="day", lights=(2, 6.0), seed=11,
                        floor="planks", wall=(0.9, 0.86, 0.78), warm=1.15),
    "living_room_night": dict(kind="living_room", size=(6.5, 5.5, 2.6), time="night", lights=(2, 9.0), seed=12,
                              floor="planks", wall=(0.78, 0.84, 0.8), warm=1.25),
}

KINDS = ("warehouse_aisle", "office", "hallway", "loading_dock", "doorstep", "living_room")
