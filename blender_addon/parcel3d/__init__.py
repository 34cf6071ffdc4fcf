"""Parcel3D: synthetic datasets of intact and damaged parcels (Blender extension + library).

Importing this package does not import Blender: ``parcel3d.core`` works in plain Python.
Blender calls :func:`register` / :func:`unregister`, which load the ``ui`` layer lazily.
"""

__version__ = "0.1.0"


def register():
    from . import ui

    ui.register()


def unregister():
    from . import ui

    ui.unregister()
