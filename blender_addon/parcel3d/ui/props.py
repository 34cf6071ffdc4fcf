"""Scene-level settings of the Parcel3D sidebar."""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty,
                       StringProperty)

from ..core.config.manifest import DEFAULTS

# Blender keeps no reference to the strings a dynamic enum returns: hold them here.
_ENUM_CACHE: dict[str, list] = {}


#: The Scene panel's "use the plan's own scene preset" choice.
FROM_PLAN = "PLAN"


def _preset_items(kind: str):
    def items(self, context):
        from .presets_store import available

        first = [(FROM_PLAN, "From Plan", "The scene preset the release was planned with")] if kind == "scenes" else []
        _ENUM_CACHE[kind] = first + [(key, label, f"{kind.title()} preset {label}") for key, label in available(kind)]
        return _ENUM_CACHE[kind]

    return items


damage_preset_items = _preset_items("damage")


def _limits(key: str) -> dict:
    from ..core.config.preset_limits import bounds

    lo, hi = bounds("damage", key)
    return {"min": lo, "max": hi}


def _load_preset_values(self, context):
    """Show the chosen preset's values (range midpoints) in the editable fields."""
    from .damage_presets import load

    preset = load(self.damage_preset)
    mid = lambda r: 0.5 * (r[0] + r[1])
    self.damage_height = mid(preset["drop"]["height_m"])
    self.damage_mass = mid(preset["material"]["mass"])
    self.damage_pressure = mid(preset["material"]["pressure_factor"])
    self.damage_bending = mid(preset["material"]["bending_stiffness"])
    self.damage_stiffness = mid(preset["material"]["stiffness"])
    self.damage_orientation = preset["drop"]["orientation"]
    self.damage_frames = preset["drop"]["frames"]
    self.damage_cells = preset["template"]["cells_longest"]
    self.damage_smoothing = preset["smoothing"]["iterations"]
    self.damage_mechanism = preset["mechanism"]
    self.damage_water, self.damage_scuff = preset["surface"]["water_p"], preset["surface"]["scuff_p"]
    self.damage_torn = preset["surface"]["torn_label_p"]
    section = preset.get(preset["mechanism"], {})
    if preset["mechanism"] == "crush":
        self.damage_face = section["face"]
        self.damage_compression = mid(section["compression"])
    elif preset["mechanism"] == "impact":
        self.damage_face = section["face"]
        self.damage_tool = section["tool"]
        self.damage_depth = mid(section["depth_rel"])
        self.damage_tool_size = mid(section["size_rel"])
        self.damage_puncture = section["puncture_p"]
    elif preset["mechanism"] == "sequence":
        self.damage_hits = round(mid(section["hits"]))


class PARCEL3D_PG_settings(bpy.types.PropertyGroup):
    use_own_seed: BoolProperty(name="Own Seed", default=False,
                               description="Use the seed below instead of the manifest's (the release's)")
    seed: IntProperty(name="Seed", default=DEFAULTS["seed"], min=0, max=2**31 - 1,
                      description="Release seed: the same seed gives the farm's exact scale factors and scores")
    variants_per_model: IntProperty(name="Variants", default=DEFAULTS["variants"]["per_model"], min=1, max=100,
                                    description="Scaled copies to make of the active model")
    damage_preset: EnumProperty(name="Preset", items=damage_preset_items, update=_load_preset_values,
                                description="Damage preset (shipped presets are read-only; saved ones live in the "
                                            "extension's user folder)")
    damage_override: BoolProperty(name="Edit Parameters", default=False,
                                  description="Use the values below instead of the preset's sampled ranges")
    # the limits are the preset loader's (core/config/preset_limits.py): a panel value is always a valid preset
    damage_height: FloatProperty(name="Drop Height", default=1.0, **_limits("drop.height_m"), unit="LENGTH")
    damage_mass: FloatProperty(name="Vertex Mass", default=0.055, **_limits("material.mass"), precision=3)
    damage_pressure: FloatProperty(name="Pressure", default=0.165, **_limits("material.pressure_factor"),
                                   description="How hard the enclosed volume pushes back (pressure factor)")
    damage_bending: FloatProperty(name="Bending Stiffness", default=10.0, **_limits("material.bending_stiffness"))
    damage_stiffness: FloatProperty(name="Stiffness", default=15.0, **_limits("material.stiffness"),
                                    description="Tension, compression and shear stiffness of the board")
    damage_orientation: EnumProperty(name="First Contact", default="any",
                                     items=[("any", "Any", "Corner, edge or face, at random"),
                                            ("corner", "Corner", "A corner hits the ground first"),
                                            ("edge", "Edge", "An edge hits the ground first"),
                                            ("face", "Face", "A face lands flat")])
    damage_frames: IntProperty(name="Frames", default=60, **_limits("drop.frames"), description="Simulated frames")
    damage_cells: IntProperty(name="Resolution", default=20, **_limits("template.cells_longest"),
                              description="Template cells along the box's longest edge")
    damage_smoothing: IntProperty(name="Smoothing", default=1, **_limits("smoothing.iterations"),
                                  description="Taubin smoothing passes")
    # crush and impact presets (the panel shows the chosen preset's mechanism)
    damage_mechanism: StringProperty(name="Mechanism", default="drop",
                                     description="How the preset damages: drop, crush, impact, a sequence of hits or "
                                                 "surface marks alone (set by the preset)")
    damage_face: EnumProperty(name="Face", default="any", description="The loaded or hit face (box frame)",
                              items=[("any", "Any", "One of the six, at random"),
                                     ("largest", "Largest", "One of the two largest faces")] +
                                    [(f, f, f"The {f} face") for f in ("+x", "-x", "+y", "-y", "+z", "-z")])
    damage_compression: FloatProperty(name="Compression", default=0.275, **_limits("crush.compression"),
                                      subtype="FACTOR", description="How far the load comes down, as a fraction "
                                                                    "of the box's height under it")
    damage_tool: EnumProperty(name="Tool", default="rod", description="What hits the face",
                              items=[("rod", "Rod", "A rod end"), ("tine", "Fork Tine", "A fork-lift tine"),
                                     ("corner", "Box Corner", "Another box's corner")])
    damage_depth: FloatProperty(name="Depth", default=0.3, **_limits("impact.depth_rel"), subtype="FACTOR",
                                description="How far the tool goes in, as a fraction of the box's shortest edge")
    damage_tool_size: FloatProperty(name="Tool Size", default=0.045, **_limits("impact.size_rel"),
                                    description="The tool's radius as a fraction of the box's longest edge")
    damage_puncture: FloatProperty(name="Tear Through", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                                   description="The chance the tool tears a hole (a puncture) into the dent")
    damage_hits: IntProperty(name="Hits", default=3, **_limits("sequence.hits"),
                             description="How many hits in a row (each drawn from the sequence preset's presets)")
    damage_water: FloatProperty(name="Water Stain", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                                description="The chance of a water stain (darker, wavy board with a tide line)")
    damage_scuff: FloatProperty(name="Scuffs", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                                description="The chance of 1-3 scuffs (pale streaks where the print is rubbed off)")
    damage_torn: FloatProperty(name="Torn Labels", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                               description="The chance that the parcel's shipping and handling labels lose a corner")

    # Material panel
    cardboard_preset: EnumProperty(name="Board", items=_preset_items("cardboard"),
                                   description="Cardboard preset: the look's parameter ranges")
    cardboard_index: IntProperty(name="Variation", default=0, min=0,
                                 description="Which draw from the preset's ranges (board i of a texture set "
                                             "baked with the same seed)")
    decal_kind: EnumProperty(name="Decal", default="shipping",
                             items=[("shipping", "Shipping Label", "Carrier label with a scannable barcode"),
                                    ("fragile", "Fragile Label", "Handling label: fragile, this side up, ..."),
                                    ("logo", "Logo", "A printed brand mark")])
    decal_artwork: IntProperty(name="Artwork", default=0, min=0, description="Which image of the label set")
    decal_offset: FloatVectorProperty(name="Offset", size=2, default=(0.0, 0.0), min=-0.5, max=0.5,
                                      description="Decal centre on the face, as fractions of its width and height")
    decal_rotation: FloatProperty(name="Rotation", default=0.0, min=-180.0, max=180.0,
                                  description="Decal rotation on the face, degrees")
    decal_scale: FloatProperty(name="Scale", default=0.4, min=0.02, max=1.0,
                               description="Decal width as a fraction of the face's shorter side")
    bake_count: IntProperty(name="Boards", default=DEFAULTS["textures"]["count"], min=1, max=10000,
                            description="Textures to bake into the output folder's assets/textures")
    bake_size: IntProperty(name="Size", default=DEFAULTS["textures"]["size"], min=16, max=8192,
                           description="Pixels per side of each baked board")

    # Scene panel
    spec_path: StringProperty(name="Spec File", subtype="FILE_PATH", default="",
                              description="A release's specs/scenes.jsonl, or a scene's annotations.json")
    spec_line: IntProperty(name="Line", default=1, min=1, description="Which spec of a .jsonl file (1 = first)")
    scene_index: IntProperty(name="Scene", default=0, min=0,
                             description="Scene index of the release plan to sample (the farm's scene i)")
    scene_preset: EnumProperty(name="Scene Preset", items=_preset_items("scenes"),
                               description="Scene preset used by Sample Scene")

    # Farm panel
    manifest_path: StringProperty(name="Manifest", subtype="FILE_PATH", default="",
                                  description="Release recipe (empty: a checkout's recipes/demo.json, else the paper's defaults)")
    shard: IntProperty(name="Shard", default=0, min=0, description="Which shard to render (scene i is in shard "
                                                                   "i % shards)")
    num_shards: IntProperty(name="Shards", default=1, min=1)
    job_label: StringProperty(name="Job", default="")
    job_progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    job_running: BoolProperty(name="Running", default=False)


CLASSES = (PARCEL3D_PG_settings,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.parcel3d = PointerProperty(type=PARCEL3D_PG_settings)


def unregister():
    del bpy.types.Scene.parcel3d
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
