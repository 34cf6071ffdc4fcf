"""The ``browse`` command: ``add_parser(sub)`` adds it to the farm's parser, ``run(args)`` runs it."""

from __future__ import annotations

import argparse
from pathlib import Path

DESCRIPTION = """\
Write a static page to browse a release: OUT/browse/index.html (default), with thumbnails, per-scene
overlays and the page's data beside it. Open it from the file system (file://); it needs no server and
loads nothing from the network. The browse folder refers to the release's images by relative paths:
keep it inside (or beside) the release it was built from.

The grid: thumbnails of every scene of Parcel3D_<split>.json, filtered by split, intact / damaged,
the damage's impact face and preset, a visibility range, occluded (visibility < 1), env map and
resting face, with a live count. A scene page (index.html#scene=<scene_id>): the image with the
projected 3D box (its +x end red), bbox2D_tight and bbox2D_proj, the instance mask, depth as a colour
map and, for damaged targets, a heat map of how far each surface point lies inside the intact box; the record's
fields; keys left / right (previous / next scene), Escape (back to the grid).

Re-running is cheap: a scene's thumbnail and overlays are remade only when its _complete.json or one
of its rgb.png, depth.exr, mask.png changed (size or modification time). A scene whose rgb.png is
missing or unreadable is one warning and is shown as missing; a scene whose records are malformed is
one warning and is left out (the summary counts them). --out must be a new or empty folder, or an
earlier browse folder (the build removes the files of scenes no longer there): any other folder, the
release itself or a folder holding it is refused. See docs/browse.md.
"""

EPILOG = """\
examples:
  python -m farm browse --release out/demo          # -> out/demo/browse/index.html
  python -m farm browse --release out/demo --out /tmp/demo-browse --workers 4
"""


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``browse`` subcommand to ``sub`` (an argparse subparsers object)."""
    from ..progress import default_workers

    p = sub.add_parser("browse", help="a static page to browse a release (thumbnails, filters, overlays)",
                       description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--release", type=Path, required=True,
                   help="release folder (with Parcel3D_<split>.json and scenes/)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder of the page (default: RELEASE/browse): new, empty or an earlier browse folder; "
                        "its files are rewritten only when they change")
    p.add_argument("--workers", type=int, default=default_workers(),
                   help="processes drawing thumbnails and overlays (default: %(default)s, the cores)")
    return p


def run(args) -> int:
    """Build the page; 0 when it was written (missing scenes are warnings, not failures)."""
    from .build import build_browser

    index = build_browser(args.release, args.out, workers=args.workers)
    print(f"browse: open {index.resolve().as_uri()}")
    return 0
