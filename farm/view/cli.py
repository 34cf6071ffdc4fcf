"""``python -m farm view``: its arguments (:func:`add_parser`) and what it does (:func:`run`).

Importing this module does not import Rerun: :func:`run` checks the arguments, then imports
:mod:`farm.view.rerun_view`; without the SDK it exits 1 with one line saying what to install.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

INSTALL = "pip install -c requirements.txt -r requirements-view.txt  (rerun-sdk[numpy1]==0.47.0)"

DESCRIPTION = """\
Write a Rerun recording (.rrd) of a release's scenes: per scene one entity subtree scenes/<scene_id>/
in the scene's camera frame (metres; x right, y down, z forward = Rerun's RDF):
  camera           the pinhole camera (K, image size)      camera/rgb    the image (rgb.png)
  camera/depth     depth.exr as a depth image (metres)     camera/mask   mask.png with its labels
  points           the depth map back-projected, subsampled, in the image's colours
  objects/<id>/box the 3D box (centre, half sizes, rotation from R_cam)
  objects/<id>/mesh   the GT mesh (model/model.obj) in place
  objects/<id>/impact an arrow from the box centre to the impact side of a damaged box
  info             the scene's records in brief
Scenes: --scene ID ... (scene ids such as train_000003), else the first --count images of --split
(default: every split, train, validation, test).

A scene that cannot be read (a missing or unreadable rgb.png, depth.exr, mask.png or model.obj) is
skipped with one warning line naming the file; the others are recorded and the summary says how many
were skipped. Exit status 0 when at least one scene was recorded, 1 when none could be (nothing is
written then) or on a bad argument. --out must end in .rrd and must not be a folder, an existing link,
FIFO or device, or a file the release publishes (listed in its SHA256SUMS); the recording is written
to a temporary file beside it and moved into place, and removed on any failure.

Open the recording with the viewer of the same version: `rerun OUT/analysis/view.rrd` (the rerun
command comes with rerun-sdk), or pass --spawn to start one and stream to it as well.

Needs the optional Rerun SDK:
  .venv/bin/""" + INSTALL + """
(docs/view.md)."""


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("view", help="a 3D Rerun recording of a release's scenes (OUT/analysis/view.rrd)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--release", type=Path, required=True, help="release folder (with Parcel3D_<split>.json)")
    p.add_argument("--scene", nargs="+", action="extend", default=None, metavar="ID",
                   help="scene ids to record (repeatable), e.g. train_000000 test_000009")
    p.add_argument("--split", nargs="+", action="extend", default=None, metavar="S",
                   help="split(s) to take scenes from (default: all)")
    p.add_argument("--count", type=_positive, default=10,
                   help="without --scene: the first N images of the split(s) (default: %(default)s)")
    p.add_argument("--max-points", type=_positive, default=40_000,
                   help="at most this many back-projected depth points per scene (default: %(default)s)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="recording to write, a name ending in .rrd (default: OUT/analysis/view.rrd); "
                        "an earlier recording of that name is replaced")
    p.add_argument("--spawn", action="store_true",
                   help="also start a Rerun viewer (rr.spawn) and stream the scenes to it")
    return p


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not a positive integer")
    return value


def run(args) -> int:
    """Record the chosen scenes; 0 when at least one was recorded (skipped scenes are warnings), 1 on
    a bad argument or when none could be."""
    from parcel3d.core.errors import Parcel3DError

    from ..report import os_error_line
    from .output import check_recording
    from .scenes import open_release, select_scenes

    out = args.out
    try:
        release = open_release(args.release)
        scenes = select_scenes(release, args.scene, args.split, None if args.scene else args.count)
        if not scenes:
            raise Parcel3DError(release.path, "the chosen split(s) have no images")
        out = check_recording(args.out if args.out is not None else release.path / "analysis" / "view.rrd",
                              release.path)
        try:
            from . import rerun_view
        except ImportError as exc:
            reason = "" if isinstance(exc, ModuleNotFoundError) else f" ({' '.join(str(exc).split())})"
            print(f"error: python -m farm view needs the Rerun SDK: {INSTALL}{reason}", file=sys.stderr)
            return 1
        out, recorded, skipped = rerun_view.write_view(scenes, out, spawn=args.spawn, max_points=args.max_points)
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"error: {os_error_line(exc, out if out is not None else args.release)}", file=sys.stderr)
        return 1
    print(f"view: {len(recorded)} scene(s) -> {out}"
          + (f" ({len(skipped)} of {len(scenes)} skipped: see the warnings above)" if skipped else "")
          + f"  (open it with: rerun {out})")
    return 0
