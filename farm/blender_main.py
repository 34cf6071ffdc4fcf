"""Run the farm's command line in a Blender binary, or in a Python that has the bpy module:

    blender -b --factory-startup --python-exit-code 1 --python farm/blender_main.py -- plan --out OUT ...
    python farm/blender_main.py plan --out OUT ...

This is how the add-on runs farm jobs from the farm shipped in its zip (no checkout, no venv).
Inside a Blender process the stages run their items inline (nothing forks a process that has
imported bpy) and ``render`` starts its workers as further Blender processes (``--blender``).
SIGINT (the add-on's Cancel) stops the farm between items, as Ctrl-C does (farm/progress.py); the
farm's handler replaces Blender's background one, which only sets a render-break flag.
"""

import signal
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import farm  # noqa: E402,F401  (registers parcel3d, adds the wheels' folders)
from farm.cli import main  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
in_blender = bool(getattr(sys.modules.get("bpy"), "app", None) and sys.modules["bpy"].app.binary_path)
if in_blender and argv[:1] == ["render"] and "--blender" not in argv:
    argv = [*argv, "--blender", sys.modules["bpy"].app.binary_path]
engine = f"Blender {sys.modules['bpy'].app.version_string}" if in_blender else sys.executable
print(f"parcel3d farm from {farm.paths.REPO_ROOT} ({engine})", file=sys.stderr, flush=True)
code = main(argv)
signal.signal(signal.SIGINT, signal.SIG_IGN)  # finished: a late cancel must not kill the shutdown (exit -2)
if code:
    sys.exit(code)
