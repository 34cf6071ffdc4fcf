"""One vocabulary: release file and stage record names are spelled only in ``core/layout.py``.

Rule (checked on the AST of every ``.py`` under ``farm/`` and ``blender_addon/parcel3d/``, except
``core/layout.py``): a string constant is a retyped name, and fails the test, when it

* equals a *file name* defined in layout.py (a constant whose last path part has a dot, or
  ``SHA256SUMS``), or a multi-part layout path (``specs/manifest.json``, ``assets/models``...);
* ends with ``/`` + such a file name (``scenes/*/*/_complete.json``);
* starts with the dataset prefix (``Parcel3D_*.json``, ``f"Parcel3D_{split}.json"``).

Not checked: docstrings, the values of ``help=`` / ``description=`` / ``epilog=`` / ``usage=`` keywords
(argparse prose), the non-leading parts of f-strings (message prose), and bare folder names such as
``"scenes"`` or ``"assets"`` (they are also preset kinds and spec keys, so too ambiguous to flag).
"""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "blender_addon" / "parcel3d" / "core" / "layout.py"
ROOTS = (REPO / "farm", REPO / "blender_addon" / "parcel3d")
PROSE_KEYWORDS = {"help", "description", "epilog", "usage"}

#: Literals in files outside the layout refactor's reach (Blender-side bl/ and ui/, farm/stages/labels.py), by (file, value) and
#: count: a new one anywhere, or one more in these files, still fails.
KNOWN: Counter = Counter()  # (file, name) -> literals allowed to stay; none today


def layout_names() -> tuple[set[str], set[str], str]:
    """(exact names, file names, dataset prefix) from layout.py's module-level string constants."""
    exact, files, prefix = set(), set(), None
    for node in ast.parse(LAYOUT.read_text(encoding="utf-8")).body:
        if not (isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            continue
        name, value = node.targets[0].id, node.value.value
        if name == "DATASET_PREFIX":
            prefix = value
            continue
        last = value.rsplit("/", 1)[-1]
        if "." in last or value == "SHA256SUMS":
            files.add(last)
            exact.add(value)
        if "/" in value or "*" in value:
            exact.add(value)
    assert prefix and {"specs/manifest.json", "rgb.png", "SHA256SUMS"} <= exact, "layout.py changed shape"
    return exact, files, prefix


def _skipped(tree: ast.AST) -> set[int]:
    """ids of the constants the rule does not look at (docstrings, prose keywords, f-string parts)."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                skip.add(id(body[0].value))
        elif isinstance(node, ast.keyword) and node.arg in PROSE_KEYWORDS:
            skip.update(id(n) for n in ast.walk(node.value))
        elif isinstance(node, ast.JoinedStr):
            skip.update(id(n) for n in node.values[1:])
    return skip


def retyped_names() -> list[tuple[str, int, str]]:
    exact, files, prefix = layout_names()
    found = []
    for root in ROOTS:
        for path in sorted(root.rglob("*.py")):
            if path == LAYOUT:
                continue
            rel = path.relative_to(REPO).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
            skip = _skipped(tree)
            for node in ast.walk(tree):
                if not (isinstance(node, ast.Constant) and isinstance(node.value, str)) or id(node) in skip:
                    continue
                s = node.value
                if s in exact or s.startswith(prefix) or any(s.endswith("/" + f) for f in files):
                    found.append((rel, node.lineno, s))
    return found


def test_layout_defines_the_names_it_is_checked_against():
    exact, files, prefix = layout_names()
    assert {"annotations.json", "rgb.png", "depth.exr", "mask.png", "damage.json", "variants.json",
            "textures.json", "labels.json", "envmaps.json", "model.json", "DATASHEET.md", "preview.jpg"} <= files
    assert prefix == "Parcel3D_"


def test_no_release_name_is_retyped_outside_layout():
    found = retyped_names()
    seen = Counter((rel, s) for rel, _, s in found)
    bad = [f"{rel}:{line}: {s!r}" for rel, line, s in found if seen[(rel, s)] > KNOWN.get((rel, s), 0)]
    assert not bad, "release names retyped outside core/layout.py (use layout.X):\n" + "\n".join(bad)


def test_the_rule_catches_a_retyped_name(tmp_path):
    """The checker itself: the forms it must flag, and the prose it must leave alone."""
    exact, files, prefix = layout_names()
    src = ('"""Doc naming rgb.png."""\n'
           'def f(folder, split, p):\n'
           '    """annotations.json"""\n'
           '    p.add_argument("--x", help="catalog.json")\n'
           '    raise ValueError(f"bad {folder}: mask.png")\n'
           '    return folder / "rgb.png", f"Parcel3D_{split}.json", "specs/manifest.json", "scenes/*/*/_complete.json"\n')
    tree = ast.parse(src)
    skip = _skipped(tree)
    hits = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and id(n) not in skip and (n.value in exact or n.value.startswith(prefix)
                                       or any(n.value.endswith("/" + f) for f in files))]
    assert sorted(hits) == sorted(["rgb.png", "Parcel3D_", "specs/manifest.json", "scenes/*/*/_complete.json"])
