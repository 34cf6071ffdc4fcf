"""Outputs of ``evaluate``: ``metrics.json`` (every number), ``report.md``, ``pr_curves.png`` and
``per_image.csv``."""

from __future__ import annotations

import math
from pathlib import Path

from parcel3d.core import tolerances as tol


def _f(x, nd=1) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def write_outputs(metrics: dict, out: Path, rows: list[dict] | None = None) -> dict[str, Path]:
    """``metrics.json``, ``pr_curves.png``, ``report.md`` and (given the per-image ``rows``)
    ``per_image.csv`` in ``out``."""
    from parcel3d.core.analysis import per_image
    from parcel3d.core.io.atomic import write_text_atomic

    from .evaluate import dump

    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "metrics.json", "report": out / "report.md", "plot": out / "pr_curves.png"}
    if rows is not None:
        paths["images"] = out / "per_image.csv"
        write_text_atomic(paths["images"], per_image.csv_text(rows))
    dump(metrics, paths["json"])
    plot_pr_curves(metrics, paths["plot"])
    write_text_atomic(paths["report"], markdown(metrics, paths["plot"].name))
    for name, p in paths.items():
        print(f"evaluate: {name:6s} {p}")
    return paths


_RANGES_2D = ("small", "medium", "large")


def _box_table(m: dict, counts: dict) -> list[str]:
    """AP2D (and mask AP) per category and overall."""
    rows = [("AP2D", m["AP2D"])] + ([("mask AP", m["APmask"])] if m["APmask"]["computed"] else [])
    head = "| | " + " | ".join(f"{label} | {label}@50 | {label}@75" for label, _ in rows)
    head += " | " + " | ".join(f"{rows[0][0]} {r}" for r in _RANGES_2D) + " | AR1 | AR10 | AR100 |"
    n_cols = head.count("|") - 1
    lines = [head, "|" + "---|" * n_cols]
    a2 = m["AP2D"]
    lines.append("| overall | " + " | ".join(f"{_f(e['AP'])} | {_f(e['AP50'])} | {_f(e['AP75'])}" for _, e in rows)
                 + " | " + " | ".join(_f(a2[f"AP-{r}"]) for r in _RANGES_2D)
                 + f" | {_f(a2['AR1'])} | {_f(a2['AR10'])} | {_f(a2['AR100'])} |")
    for name in a2["per_category"]:
        cells = " | ".join(f"{_f(e['per_category'][name]['AP'])} | {_f(e['per_category'][name]['AP50'])} | "
                           f"{_f(e['per_category'][name]['AP75'])}" for _, e in rows)
        lines.append(f"| {name} ({counts['per_category'][name]}) | {cells} | | | | | | "
                     f"{_f(a2['per_category'][name]['AR100'])} |")
    return lines


def markdown(m: dict, plot_name: str) -> str:
    c = m["counts"]
    mode = m.get("ap2d_mode", "omni3d")
    lines = [f"# Evaluation: {Path(m['predictions']).name} on {m['split']}", "",
             f"Release `{m['release']}`, split `{m['split']}`: {c['images']} images, {c['ground_truths']} ground "
             f"truths ({c['ignored_ground_truths']} ignored by Cube R-CNN's filters, {c.get('crowd_ground_truths', 0)} "
             f"crowd), {c['detections']} detections ({c.get('detections_with_3d_box', c['detections'])} with a 3D "
             f"box, {c.get('detections_with_mask', 0)} with a mask). {m['seconds']:.1f} s.", "",
             f"AP2D mode: **{mode}** (ground-truth box `{m['AP2D'].get('gt_box', 'bbox2D_trunc')}`; "
             + ("COCO's protocol, as pycocotools' COCOeval 'bbox')." if mode == "coco" else
                "Omni3D's 2D mode with Cube R-CNN's ignore filters).")]
    if m.get("warnings") or m.get("notes"):
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in m.get("warnings", []) + m.get("notes", [])]
    lines += ["", "## 2D boxes" + (" and masks" if m["APmask"]["computed"] else "") + " (percent)", ""]
    lines += _box_table(m, c)
    if not m["APmask"]["computed"]:
        lines += ["", f"Mask AP {m['APmask']['reason']}."]
    lines += ["", "## 3D boxes (percent)", ""]
    a3 = m["AP3D"]
    if a3.get("computed", True):
        lines += ["| | AP3D | AP3D@15 | AP3D@25 | AP3D@50 | AP3D near | AP3D medium | AP3D far | AR3D@100 |",
                  "|---|---|---|---|---|---|---|---|---|",
                  f"| overall | {_f(a3['AP'])} | {_f(a3['AP15'])} | {_f(a3['AP25'])} | {_f(a3['AP50'])} | "
                  f"{_f(a3['AP-near'])} | {_f(a3['AP-medium'])} | {_f(a3['AP-far'])} | {_f(a3['AR100'])} |"]
        for name, c3 in a3["per_category"].items():
            lines.append(f"| {name} ({c['per_category'][name]}) | {_f(c3['AP'])} | {_f(c3['AP15'])} | "
                         f"{_f(c3['AP25'])} | {_f(c3['AP50'])} | | | | {_f(c3['AR100'])} |")
    else:
        lines.append(f"AP3D {a3['reason']}.")
    me = m["mesh"]
    if me.get("computed", True):
        lines += ["", f"## Meshes ({me['source']}; {me['pairs']} detection/ground-truth pairs with 2D IoU > "
                      f"{tol.MESH_AP_BOX_IOU})", "",
                  "Means over each ground truth's best-scoring overlapping detection, gt-10 scale.", "",
                  "| | matched / GT | Mesh AP | Chamfer-L2 | normal cons. | abs normal cons. | F1@0.1 | F1@0.2 | "
                  "F1@0.3 | F1@0.4 | F1@0.5 |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, e in me["per_category"].items():
            lines.append(f"| {name} | {e['matched']} / {e['ground_truths']} | {_f(e['mesh_AP'])} | "
                         f"{_f(e.get('chamfer_l2'), 4)} | {_f(e.get('normal_consistency'), 4)} | "
                         f"{_f(e.get('abs_normal_consistency'), 4)} | "
                         + " | ".join(_f(e.get(f'f1@{t:g}')) for t in tol.F1_THRESHOLDS) + " |")
    else:
        lines += ["", "## Meshes", "", f"Mesh metrics {me['reason']}."]
    lines += _per_image_lines(m)
    lines += ["", f"![precision / recall]({plot_name})", "", "## Protocol", ""]
    lines += [f"- **{k}**: {v}" for k, v in m["protocol"].items()]
    lines += ["- **sampling floor**: two independent 10,000-point samplings of one exact cuboid score Chamfer-L2 "
              "0.015-0.038, normal consistency ~0.979, F1@0.1 73-41, F1@0.3 100-99.2 (flat 3:2:1 box to cube; "
              "see README); differences below that are noise.", ""]
    return "\n".join(lines)


def _per_image_lines(m: dict) -> list[str]:
    pi = m.get("per_image")
    if not pi:
        return []
    lines = ["", f"## Per image (`{pi['file']}`; 2D IoU {pi['iou_2d']})", "",
             f"{pi['images']} images: {pi['clean']} with every ground truth found and no false positive, "
             f"{pi['with_misses']} with misses, {pi['with_false_positives']} with false positives, "
             f"{pi['without_ground_truth']} without ground truth."]
    if pi["worst"]:
        lines += ["", "| image | file | GT | detections | TP | FP | missed | best IoU per GT |",
                  "|---|---|---|---|---|---|---|---|"]
        lines += [f"| {r['image_id']} | {r['file']} | {r['gt']} | {r['detections']} | {r['tp_2d']} | {r['fp_2d']} | "
                  f"{r['missed_2d']} | {r['best_iou_2d'].replace(';', ', ')} |" for r in pi["worst"]]
    return lines


def plot_pr_curves(m: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from parcel3d.core.io.atomic import write_bytes_atomic
    import io

    modes = [k for k in ("AP3D", "AP2D", "APmask") if m[k].get("computed", True)]
    fig, axes = plt.subplots(1, len(modes), figsize=(5.5 * len(modes), 4.4), squeeze=False)
    axes = axes[0]
    styles = {"normal box": "-", "damaged box": "--", "overall": ":"}
    for ax, mode in zip(axes, modes):
        for ti, (t, curves) in enumerate(m[mode]["pr_curves"].items()):
            for name, prec in curves.items():
                if all(v is None for v in prec):
                    continue
                rec = [i / (len(prec) - 1) for i in range(len(prec))]
                ax.plot(rec, [float("nan") if v is None else v for v in prec], styles.get(name, "-"),
                        color=f"C{ti}", label=f"IoU {t} {name}")
        ax.set_xlim(0, 1.0)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_title(f"{mode} ({_f(m[mode]['AP'])})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
