"""core/ must import and run where Blender is absent: prove it in a process where bpy fails."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CORE = REPO / "blender_addon" / "parcel3d" / "core"

BLOCKER = r"""
import sys, importlib.abc
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('bpy', 'mathutils', 'bmesh', '_bpy'):
            raise ImportError(f'{name} is blocked in this test')
sys.meta_path.insert(0, Block())
try:
    import bpy
except ImportError:
    pass
else:
    raise SystemExit('blocker failed')
sys.path.insert(0, sys.argv[1])
import pkgutil, importlib
import parcel3d.core as core
names = [m.name for m in pkgutil.walk_packages(core.__path__, 'parcel3d.core.') if not m.ispkg]
for n in names:
    importlib.import_module(n)
import trimesh
from parcel3d.core.config.recipe import CuboidSettings
from parcel3d.core.geometry.cuboid import score_cuboid, classify
s = score_cuboid(trimesh.creation.box((0.3, 0.2, 0.1)), CuboidSettings())
assert classify(s.chamfer, s.normal_consistency, CuboidSettings()) == 'picked'
leaked = [m for m in sys.modules if m.split('.')[0] in ('bpy', 'mathutils', 'bmesh')]
assert not leaked, leaked
print('core ok:', len(names), 'modules')
"""


def test_core_runs_where_bpy_cannot_be_imported():
    proc = subprocess.run([sys.executable, "-c", BLOCKER, str(REPO / "blender_addon")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    count = int(proc.stdout.split()[2])
    assert count == len([p for p in CORE.rglob("*.py") if p.name != "__init__.py"])


def test_no_blender_import_statements_in_core():
    import re

    pattern = re.compile(r"^\s*(import|from)\s+(bpy|mathutils|bmesh)\b", re.M)
    offenders = [p.name for p in CORE.rglob("*.py") if pattern.search(p.read_text())]
    assert offenders == []


def _imports(path, package: str) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved from ``package``)."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.add(name)
            out |= {f"{name}.{a.name}" for a in node.names}
    return out


def test_import_layers_point_down_only():
    """ui -> bl -> core; farm -> bl, core: core imports neither bl, ui nor farm; bl neither ui nor farm;
    the farm never the ui."""
    addon = REPO / "blender_addon"
    forbidden = {"core": ("parcel3d.bl", "parcel3d.ui", "farm"), "bl": ("parcel3d.ui", "farm"),
                 "farm": ("parcel3d.ui",)}
    offenders, checked = [], 0
    for layer, banned in forbidden.items():
        root = REPO / "farm" if layer == "farm" else addon / "parcel3d" / layer
        for path in root.rglob("*.py"):
            rel = path.relative_to(REPO if layer == "farm" else addon).with_suffix("")
            parts = list(rel.parts)
            package = ".".join(parts if parts[-1] == "__init__" else parts[:-1]).removesuffix(".__init__")
            for name in _imports(path, package):
                if any(name == b or name.startswith(b + ".") for b in banned):
                    offenders.append(f"{path.relative_to(REPO)}: imports {name}")
            checked += 1
    assert checked > 150
    assert offenders == []
