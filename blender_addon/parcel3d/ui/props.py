"""Scene-level settings of the Parcel3D sidebar."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from ..core.manifest import DEFAULTS


def damage_preset_items(self, context):
    from .damage_presets import available

    return [(key, label, f"Damage preset {label}") for key, label in available()]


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


class PARCEL3D_PG_settings(bpy.types.PropertyGroup):
    seed: IntProperty(name="Seed", default=DEFAULTS["seed"], min=0,
                      description="Release seed: the same seed gives the farm's exact scale factors and scores")
    variants_per_model: IntProperty(name="Variants", default=DEFAULTS["variants"]["per_model"], min=1, max=100,
                                    description="Scaled copies to make of the active model")
    damage_preset: EnumProperty(name="Preset", items=damage_preset_items, update=_load_preset_values,
                                description="Damage preset (shipped presets are read-only; saved ones live in the "
                                            "extension's user folder)")
    damage_override: BoolProperty(name="Edit Parameters", default=False,
                                  description="Use the values below instead of the preset's sampled ranges")
    damage_height: FloatProperty(name="Drop Height", default=1.0, min=0.05, max=10.0, unit="LENGTH")
    damage_mass: FloatProperty(name="Vertex Mass", default=0.055, min=0.001, max=1.0, precision=3)
    damage_pressure: FloatProperty(name="Pressure", default=0.16, min=0.0, max=5.0,
                                   description="How hard the enclosed volume pushes back (pressure factor)")
    damage_bending: FloatProperty(name="Bending Stiffness", default=10.0, min=0.0, max=100.0)
    damage_stiffness: FloatProperty(name="Stiffness", default=15.0, min=0.1, max=100.0,
                                    description="Tension, compression and shear stiffness of the board")
    damage_orientation: EnumProperty(name="First Contact", default="any",
                                     items=[("any", "Any", "Corner, edge or face, at random"),
                                            ("corner", "Corner", "A corner hits the ground first"),
                                            ("edge", "Edge", "An edge hits the ground first"),
                                            ("face", "Face", "A face lands flat")])
    damage_frames: IntProperty(name="Frames", default=60, min=10, max=500, description="Simulated frames")
    damage_cells: IntProperty(name="Resolution", default=20, min=2, max=80,
                              description="Template cells along the box's longest edge")
    damage_smoothing: IntProperty(name="Smoothing", default=1, min=0, max=20, description="Taubin smoothing passes")


CLASSES = (PARCEL3D_PG_settings,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.parcel3d = PointerProperty(type=PARCEL3D_PG_settings)


def unregister():
    del bpy.types.Scene.parcel3d
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
