"""Command line of the analysis toolkit: ``evaluate``, ``damage-report``, ``sides`` (all argparse here).

``farm/cli.py`` calls :func:`add_parsers` while building its parser and :func:`dispatch` first when
running a command (``None`` = not an analysis command).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

COMMANDS = ("evaluate", "damage-report", "sides")


def _fmt(p):
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    return p


def add_parsers(sub) -> None:
    from parcel3d.core import tolerances as tol

    from ..progress import default_workers

    p = _fmt(sub.add_parser(
        "evaluate", help="AP2D (COCO), mask AP, AP3D (Omni3D) and mesh metrics of predictions on a release split",
        description="Evaluate detections against a release split (OUT/Parcel3D_<split>.json).\n\n"
                    "Inputs: predictions in the COCO / Cube R-CNN / Omni3D results format: a JSON list of detections\n"
                    "(or of {image_id, instances: [...]}) with image_id, category_id (0 normal box, 1 damaged box)\n"
                    "or category_name, score, and any of:\n"
                    "  bbox [x, y, w, h]                   a 2D box (COCO results format);\n"
                    "  segmentation                        a mask: COCO RLE {size: [h, w], counts: str or list}\n"
                    "                                      of the image's size, or polygons [[x0, y0, x1, y1, ...]];\n"
                    "  bbox3D (8 x 3 corners, Omni3D order) or center_cam + dimensions [W, H, L] + R_cam (or pose):\n"
                    "                                      a 3D box (some of its keys without the others: an error).\n"
                    "A detection without bbox gets its mask's bounding box, else its projected 3D box. Optional per\n"
                    "detection: a mesh, an OBJ in --meshes DIR named <image_id>_<rank>.obj (rank = order of the\n"
                    "detection among its image's detections in the file) or given by its 'mesh' key. Without\n"
                    "--meshes the predicted 3D boxes themselves are scored as meshes.\n\n"
                    "What is computed:\n"
                    "  AP2D     always. --ap2d-mode coco (default): COCO's protocol exactly as pycocotools' COCOeval\n"
                    "           'bbox' on the annotations' bbox (the tight box of the mask): IoU 0.50:0.05:0.95,\n"
                    "           101 recall points, maxDets 1/10/100, area ranges small/medium/large from the\n"
                    "           annotations' area, only iscrowd ignored. --ap2d-mode omni3d: Omni3D's 2D mode\n"
                    "           (ground-truth box bbox2D_trunc, Cube R-CNN's ignore filters).\n"
                    "  mask AP  when every detection has a segmentation: COCO's 'segm' protocol against the\n"
                    "           annotations' segmentation RLE.\n"
                    "  AP3D     when every detection has a 3D box: Omni3D's protocol, IoU 0.05:0.05:0.50 (exact\n"
                    "           oriented-box IoU), depth ranges near/medium/far, AP3D@15/25/50. Predictions\n"
                    "           without 3D boxes (or with them on only some detections) are evaluated in 2D, and\n"
                    "           AP3D is reported as 'not computed' (with how many detections lack one), not as 0.\n"
                    "  meshes   Mesh R-CNN metrics at gt-10 scale with 10,000 samples (Chamfer-L2, normal\n"
                    "           consistency, F1@0.1..0.5) and Mesh AP (2D box IoU > 0.5 and F1@0.3 > 0.5), for\n"
                    "           normal and damaged boxes separately; needs --meshes (omni3d / pix3d frame) or a 3D\n"
                    "           box on every detection.\n"
                    f"A category with fewer than {tol.MIN_GT_PER_CATEGORY} ground truths in the split gets a warning "
                    "(its AP means\nlittle).\n\n"
                    "Outputs (default OUT/analysis/evaluate/<split>-<predictions name>/): report.md (says the AP2D\n"
                    "mode), metrics.json (every number), pr_curves.png, per_image.csv (per image: ground truths,\n"
                    "ignored ones, detections, true / false positives and misses at 2D IoU 0.5 and 3D IoU 0.25,\n"
                    "best IoU per ground truth; columns in docs/analysis.md)."))
    p.add_argument("--release", type=Path, required=True, help="release folder (with Parcel3D_<split>.json)")
    p.add_argument("--split", default="test", help="split to evaluate (default: %(default)s)")
    p.add_argument("--predictions", type=Path, help="predictions JSON (COCO / Cube R-CNN / Omni3D results format)")
    p.add_argument("--ap2d-mode", choices=["coco", "omni3d"], default="coco",
                   help="AP2D protocol: COCO's on the annotations' bbox, or Omni3D's 2D mode on bbox2D_trunc with "
                        "Cube R-CNN's ignore filters (default: %(default)s); also the 2D box --write-gt writes and "
                        "the mesh metrics pair with")
    p.add_argument("--meshes", type=Path, help="folder of predicted meshes (OBJ), see above")
    p.add_argument("--mesh-frame", choices=["omni3d", "pix3d", "object"], default="omni3d",
                   help="frame of the predicted meshes: Omni3D camera (x right, y down), Pix3D camera (x left, "
                        "y up; model_R / model_t style), or each detection's box frame (default: %(default)s)")
    p.add_argument("--samples", type=int, default=tol.MESH_SAMPLES, help="surface samples per mesh (default: %(default)s)")
    p.add_argument("--out", type=Path, help="output folder (default: under OUT/analysis/evaluate/)")
    p.add_argument("--write-gt", type=Path, metavar="DIR",
                   help="instead: write the split's ground truth as predictions (DIR/predictions.json: the 2D box of "
                        "--ap2d-mode, the mask, the 3D box) and its GT meshes (DIR/meshes/) - the sanity check that "
                        "scores 100 - and exit")

    p = _fmt(sub.add_parser(
        "damage-report", help="quantify damaged parcels: deformation, regions, voxel difference, patterns",
        description="Compare every damaged parcel with its original cuboid (paper, Sec. 6).\n\n"
                    "Inputs: a release (--release OUT: damaged annotations, their GT meshes in the box frame and\n"
                    "'dimensions') or a damage stage folder (--damage DIR: <model>/<k>/model.obj + damage.json).\n\n"
                    "Per parcel: volume ratio; per-point deformation (10,000 samples of the cuboid surface, each\n"
                    "with its exact distance to the deformed mesh); deformed regions by DBSCAN in (x, y, z,\n"
                    "distance) with count, area and depth; normalised voxel difference (union - intersection) /\n"
                    "union. Release level: k-means clustering of damage patterns.\n\n"
                    "Outputs (default OUT/analysis/damage/ or DIR/analysis/): damage_report.json, damage_report.md,\n"
                    "parcels/<name>.png (deformation heat map), summary.png (all parcels), patterns.png."))
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--release", type=Path, help="release folder")
    src.add_argument("--damage", type=Path, metavar="DIR", help="damage stage folder (python -m farm damage --out DIR)")
    p.add_argument("--split", action="append", default=None, help="split(s) of the release (default: all)")
    p.add_argument("--samples", type=int, default=tol.CUBOID_SAMPLES, help="cuboid surface samples (default: %(default)s)")
    p.add_argument("--voxels", type=int, default=tol.VOXEL_RESOLUTION,
                   help="voxels along the cuboid's longest edge (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default: %(default)s)")
    p.add_argument("--out", type=Path, help="output folder")
    p.add_argument("--workers", type=int, default=default_workers(), help="parallel processes (default: %(default)s)")

    p = _fmt(sub.add_parser(
        "sides", help="rectified fixed-scale side views of every parcel's box faces; --compare A B",
        description="Side views for tampering detection (paper, Sec. 6).\n\n"
                    "For each annotated parcel of the release, each visible face of its 3D box is rectified into an\n"
                    "image at a fixed scale (--px-per-cm, from the box's metric size), named by the face in the box\n"
                    "frame (+x/-x: length ends, +y bottom / -y top, +z/-z: width sides), with a validity mask\n"
                    "(alpha: seen, unoccluded, inside the image).\n"
                    "Outputs (default OUT/analysis/sides/): <split>/<scene>/face_<f>.png (RGBA), sides.json,\n"
                    "sheet.png; sides.png (overview), sides.json (index).\n\n"
                    "--compare A B: two observations of one parcel (scene ids of --release, scene folders or their\n"
                    "annotations.json): per common face a change map and a score (mean colour difference after\n"
                    "per-face normalisation; the box frame's half-turn ambiguity is tried too). Outputs (default\n"
                    "OUT/analysis/sides/compare/A__B/): compare.json, compare.png, change_<f>.png."))
    p.add_argument("--release", type=Path, help="release folder (required unless --compare gets two scene folders)")
    p.add_argument("--split", action="append", default=None, help="split(s) (default: all)")
    p.add_argument("--px-per-cm", type=float, default=tol.PX_PER_CM, help="rectified scale (default: %(default)s)")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two observations instead")
    p.add_argument("--out", type=Path, help="output folder")


def dispatch(args) -> int | None:
    """Run an analysis command; None when ``args.command`` is not one."""
    if getattr(args, "command", None) not in COMMANDS:
        return None
    from parcel3d.core.errors import Parcel3DError

    try:
        return _run(args)
    except Parcel3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        from ..report import os_error_line

        print(f"error: {os_error_line(exc)}", file=sys.stderr)
        return 1


def _check_release(path: Path) -> None:
    from .release_io import AnalysisError

    if not Path(path).is_dir():
        raise AnalysisError(path, "release folder does not exist")


def _run(args) -> int:
    from .release_io import AnalysisError, release_splits

    if args.command == "evaluate":
        _check_release(args.release)
        if args.write_gt:
            return _write_gt(args)
        if args.predictions is None:
            raise AnalysisError(None, "evaluate needs --predictions FILE (or --write-gt DIR)")
        if args.samples < 100:
            raise AnalysisError(None, "--samples must be at least 100")
        from .evaluate import run_evaluate

        m = run_evaluate(args.release, args.split, args.predictions, args.meshes, args.mesh_frame, args.out,
                         samples=args.samples, ap2d_mode=args.ap2d_mode)
        print(f"evaluate: {_summary_line(m)}")
        return 0
    if args.command == "damage-report":
        from parcel3d.core.analysis.deformation import DamageParams

        from .damage_report import run_damage_report

        if args.release is not None:
            _check_release(args.release)
        elif not args.damage.is_dir():
            raise AnalysisError(args.damage, "damage folder does not exist")
        params = DamageParams(samples=args.samples, voxel_resolution=args.voxels, seed=args.seed)
        _, failed = run_damage_report(args.release, args.damage, args.split, args.out, params, args.workers)
        return 1 if failed else 0
    if args.px_per_cm <= 0:
        raise AnalysisError(None, "--px-per-cm must be positive")
    if args.compare:
        from .sides import run_compare

        if args.release is not None:
            _check_release(args.release)
        run_compare(args.release, args.compare[0], args.compare[1], args.out, args.px_per_cm)
        return 0
    if args.release is None:
        raise AnalysisError(None, "sides needs --release OUT (or --compare A B)")
    _check_release(args.release)
    from .sides import run_sides

    run_sides(args.release, args.split or release_splits(args.release), args.out, args.px_per_cm)
    return 0


def _summary_line(m: dict) -> str:
    """AP2D (mode), mask AP and AP3D of :func:`run_evaluate`'s metrics on one line."""
    a2, am, a3 = m["AP2D"], m["APmask"], m["AP3D"]
    parts = [f"AP2D ({m['ap2d_mode']}) {a2['AP']:.1f}  AP2D@50/75 {a2['AP50']:.1f} / {a2['AP75']:.1f}"]
    if am["computed"]:
        parts.append(f"mask AP {am['AP']:.1f}")
    if a3["computed"]:
        parts.append(f"AP3D {a3['AP']:.1f}  AP3D@15/25/50 {a3['AP15']:.1f} / {a3['AP25']:.1f} / {a3['AP50']:.1f}")
    else:
        parts.append("AP3D not computed")
    return "  ".join(parts) + f"  ({m['counts']['detections']} detections, {m['counts']['ground_truths']} ground truths)"


def _write_gt(args) -> int:
    import numpy as np

    from parcel3d.core.io.objio import write_obj

    from .evaluate import dump, gt_as_predictions
    from .release_io import load_split, mesh_arrays

    doc = load_split(args.release, args.split)
    preds = gt_as_predictions(doc, args.ap2d_mode)
    meshes = args.write_gt / "meshes"
    rank: dict[int, int] = {}
    for ann in doc["annotations"]:
        r = rank.get(ann["image_id"], 0)
        rank[ann["image_id"]] = r + 1
        v, f = mesh_arrays(Path(args.release) / ann["model"])
        write_obj(meshes / f"{ann['image_id']}_{r}.obj", v @ np.asarray(ann["R_cam"]).T + np.asarray(ann["center_cam"]), f)
    dump(preds, args.write_gt / "predictions.json")
    print(f"evaluate --write-gt: {len(preds)} ground truths as predictions -> {args.write_gt / 'predictions.json'}, "
          f"meshes in {meshes}")
    return 0
