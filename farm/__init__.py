"""Parcel3D farm: command line and orchestration (``python -m farm --help``).

The farm imports the add-on's pure ``core`` package (and, inside render workers only, ``bl``).
From a checkout, ``blender_addon/`` is put on ``sys.path`` here so the same code serves the add-on,
the farm and a real ``blender -b --python`` worker without installing anything. Shipped inside
the extension zip, the farm's parent folder *is* the add-on package and is registered as
``parcel3d``; ``PARCEL3D_SITE`` (set by the add-on's jobs) names the folders of the extension's
wheels, appended after the interpreter's own packages (so Blender's bundled numpy wins).
"""

import os
import sys

# Single-threaded BLAS, set before numpy loads: multi-threaded reductions sum in a different order
# in a parent and its forked workers, which flips near-ties (e.g. the OBB of a ball) and would make
# results depend on the worker count. The farm parallelises over processes instead.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# The farm's Blender sessions get an extensions folder of their own. A factory reset (the farm does
# one per scene) synchronises the extensions folder's installed wheels with the extensions enabled
# after the reset -- none -- and so deletes the wheels of the user's extensions, this add-on's
# included, from under a running Blender. (The bpy wheel shares Blender's user folders.)
def _private_temp_folder() -> str:
    """``$TMPDIR/parcel3d-<uid>``, made by us and ours alone (0700): a folder someone else planted there
    (or a symlink to elsewhere) is never written through; a fresh private folder is used instead."""
    import stat
    import tempfile

    uid = getattr(os, "getuid", lambda: None)()
    path = os.path.join(tempfile.gettempdir(), f"parcel3d-{uid if uid is not None else 'user'}")
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError:
        return tempfile.mkdtemp(prefix="parcel3d-")
    info = os.lstat(path)
    if not stat.S_ISDIR(info.st_mode) or (uid is not None and (info.st_uid != uid or info.st_mode & 0o022)):
        return tempfile.mkdtemp(prefix="parcel3d-")
    return path


if "BLENDER_USER_EXTENSIONS" not in os.environ:
    os.environ["BLENDER_USER_EXTENSIONS"] = os.path.join(_private_temp_folder(), "blender-extensions")

from .paths import ADDON_DIR, BUNDLED_IN  # noqa: E402

for _site in os.environ.get("PARCEL3D_SITE", "").split(os.pathsep):
    if _site and _site not in sys.path:
        sys.path.append(_site)

if BUNDLED_IN is not None:
    if "parcel3d" not in sys.modules:
        import importlib.util

        _spec = importlib.util.spec_from_file_location("parcel3d", BUNDLED_IN / "__init__.py",
                                                       submodule_search_locations=[str(BUNDLED_IN)])
        _module = importlib.util.module_from_spec(_spec)
        sys.modules["parcel3d"] = _module
        _spec.loader.exec_module(_module)
elif str(ADDON_DIR) not in sys.path:
    sys.path.insert(0, str(ADDON_DIR))
