"""Run by ``python -m farm compat`` with one engine's Python (not imported by the farm):

    python compat_session.py site DEST                 # bpy and what it requires, linked into DEST
    python -S compat_session.py addon ZIP MODEL SPEC HOME   # (PYTHONPATH=DEST) the install check

``site`` builds a folder that looks like a Blender binary's bundled Python (bpy, numpy, requests,
...): the ``addon`` session runs on it alone, without the venv's site-packages, so whatever else
the add-on imports has to come from the zip's wheels. ``addon`` installs the zip into a fresh user
folder, enables it, runs one operator per panel, checks the wheels' origin and the user presets'
folder, disables it and prints one ``REPORT {json}`` line.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

WHEEL_IMPORTS = ("trimesh", "scipy.spatial", "manifold3d", "OpenEXR", "PIL.Image", "rtree", "tqdm")


def build_site(dest: Path) -> list[str]:
    """Link bpy and every package it requires (normalised names, returned sorted) into ``dest``."""
    from importlib import metadata

    seen: dict = {}

    def walk(name: str) -> None:
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen:
            return
        try:
            seen[key] = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            return
        for req in seen[key].requires or []:
            if ";" not in req or "extra" not in req.split(";", 1)[1]:
                walk(re.split(r"[ ;<>=!~\[(]", req, maxsplit=1)[0])

    walk("bpy")
    dest.mkdir(parents=True, exist_ok=True)
    for dist in seen.values():
        for top in {str(f).split("/")[0] for f in dist.files if not str(f).startswith("..")} - {"__pycache__"}:
            if not (dest / top).exists() and Path(dist.locate_file(top)).exists():
                (dest / top).symlink_to(dist.locate_file(top))
    return sorted(seen)


def addon_session(zip_path: str, model: str, spec_file: str, home: str) -> dict:
    import importlib

    import bpy

    report = {"blender": bpy.app.version_string, "python": sys.version.split()[0]}
    report["install"] = sorted(bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                                        enable_on_install=True))
    module = "bl_ext.user_default.parcel3d"
    report["enabled"] = module in bpy.context.preferences.addons
    wheels = {}
    for name in WHEEL_IMPORTS:
        try:
            origin = importlib.import_module(name).__file__
            wheels[name] = str(Path(origin).resolve()).startswith(str(Path(home, "extensions").resolve()))
        except Exception as exc:  # a missing or broken wheel
            wheels[name] = f"{type(exc).__name__}: {exc}"
    report["wheels"] = wheels
    report["panels"] = sorted(n for n in dir(bpy.types) if n.startswith("PARCEL3D_PT"))
    ui = sys.modules[module + ".ui"]
    expected = sorted(cls.bl_idname.split(".", 1)[1] for cls in ui.OPERATORS)
    report["operators"] = [len([n for n in expected if hasattr(bpy.ops.parcel3d, n)]), len(expected)]
    ops = {}
    for panel, call in (("assets", lambda: bpy.ops.parcel3d.import_gso(directory=model)),
                        ("damage", lambda: bpy.ops.parcel3d.save_damage_preset(name="from_compat")),
                        ("material", lambda: bpy.ops.parcel3d.apply_cardboard()),
                        ("scene", lambda: (setattr(bpy.context.scene.parcel3d, "spec_path", spec_file),
                                           bpy.ops.parcel3d.load_scene_spec())[1]),
                        ("farm", lambda: bpy.ops.parcel3d.open_release_folder())):
        try:
            ops[panel] = sorted(call())
        except Exception as exc:
            ops[panel] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
    report["ops"] = ops
    # the artist's data folder (PARCEL3D_DATA here), never inside the extension that uninstall deletes
    user = Path(os.environ["PARCEL3D_DATA"], "presets", "damage", "from_compat.json")
    report["user_preset"] = user.is_file()
    bpy.ops.preferences.addon_disable(module=module)
    report["left"] = sorted(n for n in dir(bpy.types) if n.startswith("PARCEL3D")) + \
        (["Scene.parcel3d"] if hasattr(bpy.types.Scene, "parcel3d") else []) + \
        [f"bpy.ops.parcel3d.{n}" for n in dir(bpy.ops.parcel3d) if not n.startswith("_")]
    return report


if __name__ == "__main__":
    if sys.argv[1] == "site":
        print("SITE " + json.dumps(build_site(Path(sys.argv[2]))))
    else:
        print("REPORT " + json.dumps(addon_session(*sys.argv[2:6])), flush=True)
