"""Operators, panels, properties and preferences: thin wrappers over ``bl`` and ``core``."""

import bpy

from . import (operators, ops_farm, ops_material, ops_presets, ops_quantify, ops_scene, panels, preferences, props)

_OPERATOR_MODULES = (operators, ops_presets, ops_material, ops_scene, ops_farm, ops_quantify)
OPERATORS = tuple(cls for module in _OPERATOR_MODULES for cls in module.CLASSES)


def register():
    preferences.register()
    props.register()
    for cls in OPERATORS:
        bpy.utils.register_class(cls)
    panels.register()


def unregister():
    panels.unregister()
    for cls in reversed(OPERATORS):
        bpy.utils.unregister_class(cls)
    props.unregister()
    preferences.unregister()
