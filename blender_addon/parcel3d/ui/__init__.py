"""Operators, panels and properties: thin wrappers over ``bl`` and ``core``."""

from . import operators, panels, props

_MODULES = (props, operators, panels)


def register():
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
