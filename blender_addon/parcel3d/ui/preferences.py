"""Add-on preferences: where assets come from, where results go, how many workers."""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from ..core.config.recipe import RenderSettings

ADDON_ID = __package__.rpartition(".")[0]  # "parcel3d", or "bl_ext.<repo>.parcel3d" as an extension


class PARCEL3D_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    gso_roots: StringProperty(name="GSO Roots", subtype="DIR_PATH", default="",
                              description="Folder of Google Scanned Objects models (folders or zips); several "
                                          "folders separated by ';'")
    hdri_folder: StringProperty(name="HDRI Folder", subtype="DIR_PATH", default="",
                                description="Environment maps (.hdr / .exr) for scenes; empty: procedural sky")
    output_folder: StringProperty(name="Output Folder", subtype="DIR_PATH", default="",
                                  description="Release folder that plans, renders and baked textures go to "
                                              "(empty: 'releases/gui' in the data folder)")
    data_folder: StringProperty(name="Data Folder", subtype="DIR_PATH", default="",
                                description="Your Parcel3D data: user presets, the default release folder, models "
                                            "extracted from zips, decal artwork. Outside the extension, so "
                                            "uninstalling it keeps them (empty: ~/Parcel3D)")
    workers: IntProperty(name="Workers", default=max(1, (os.cpu_count() or 1) // RenderSettings().cores_per_worker), min=1, max=256,
                         description="Render worker processes for farm jobs")
    render_device: EnumProperty(
        name="Render Device", default="cpu",
        items=[("cpu", "CPU", "Cycles on the CPU: the same pixels on every machine (the farm's default)"),
               ("gpu", "GPU", "The first GPU backend with a device (OptiX, CUDA, HIP, oneAPI, Metal); an error "
                              "without one"),
               ("auto", "Auto", "A GPU when there is one, else the CPU (says so)")],
        description="render.device for Preview Render and Render Shard jobs (pixels are reproducible per device kind)")
    checkout: StringProperty(name="Parcel3D Checkout", subtype="DIR_PATH", default="",
                             description="A repository whose farm/ and .venv run the farm jobs (empty: the farm "
                                         "shipped in this extension, or the checkout the add-on sits in)")

    def draw(self, context):
        layout = self.layout
        for name in ("gso_roots", "hdri_folder", "output_folder", "data_folder", "workers", "render_device",
                     "checkout"):
            layout.prop(self, name)
        from ..core.errors import Parcel3DError
        from .presets_store import user_root

        try:
            layout.label(text=f"User presets: {user_root()}", icon="PRESET")
        except Parcel3DError as exc:
            layout.label(text=str(exc), icon="ERROR")


_DEFAULTS = SimpleNamespace(gso_roots="", hdri_folder="", output_folder="", data_folder="", workers=1,
                            render_device="cpu", checkout="")
#: The data folder when the preference is empty (``$PARCEL3D_DATA`` overrides it, e.g. for tests).
DEFAULT_DATA = "~/Parcel3D"


def prefs(context=None):
    """The preferences, or their defaults when the add-on runs unregistered as an extension."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    return addon.preferences if addon is not None and addon.preferences is not None else _DEFAULTS


def data_folder(*parts: str, context=None) -> Path:
    """A folder inside the artist's data folder (created): where the add-on keeps what an artist
    makes, never inside the extension (which uninstalling deletes)."""
    chosen = prefs(context).data_folder
    base = Path(bpy.path.abspath(chosen)) if chosen else \
        Path(os.environ.get("PARCEL3D_DATA", DEFAULT_DATA)).expanduser()
    folder = base.joinpath(*parts)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from ..core.errors import ConfigError

        raise ConfigError(folder, f"cannot use as the Parcel3D data folder ({exc.strerror or exc}); set "
                                  "Preferences > Add-ons > Parcel3D > Data Folder") from None
    return folder


def output_folder(context=None) -> str:
    folder = bpy.path.abspath(prefs(context).output_folder) if prefs(context).output_folder else ""
    return folder or str(data_folder("releases", "gui", context=context))


CLASSES = (PARCEL3D_AP_preferences,)


register, unregister = bpy.utils.register_classes_factory(CLASSES)
