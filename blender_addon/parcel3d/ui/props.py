"""Scene-level settings of the Parcel3D sidebar."""

import bpy
from bpy.props import IntProperty, PointerProperty

from ..core.manifest import DEFAULTS


class PARCEL3D_PG_settings(bpy.types.PropertyGroup):
    seed: IntProperty(name="Seed", default=DEFAULTS["seed"], min=0,
                      description="Release seed: the same seed gives the farm's exact scale factors and scores")
    variants_per_model: IntProperty(name="Variants", default=DEFAULTS["variants"]["per_model"], min=1, max=100,
                                    description="Scaled copies to make of the active model")


CLASSES = (PARCEL3D_PG_settings,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.parcel3d = PointerProperty(type=PARCEL3D_PG_settings)


def unregister():
    del bpy.types.Scene.parcel3d
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
