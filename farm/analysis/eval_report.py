"""Outputs of ``evaluate``: ``metrics.json`` (every number), ``report.md`` and ``pr_curves.png``."""

from __future__ import annotations

import math
from pathlib import Path

from parcel3d.core import tolerances as tol


def _f(x, nd=1) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def write_outputs(metrics: dict, out: Path) -> dict[str, Path]:
    from .evaluate import dump

    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "metrics.json", "report": out / "report.md", "plot": out / "pr_curves.png"}
    dump(metrics, paths["json"])
    plot_pr_curves(metrics, paths["plot"])
    from parcel3d.core.io.atomic import write_text_atomic

    write_text_atomic(paths["report"], markdown(metrics, paths["plot"].name))
    for name, p in paths.items():
        print(f"evaluate: {name:6s} {p}")
    return paths


def markdown(m: dict, plot_name: str) -> str:
    c = m["counts"]
    lines = [f"# Evaluation: {Path(m['predictions']).name} on {m['split']}", "",
             f"Release `{m['release']}`, split `{m['split']}`: {c['images']} images, {c['ground_truths']} ground "
             f"truths ({c['ignored_ground_truths']} ignored), {c['detections']} detections. "
             f"{m['seconds']:.1f} s.", "",
             "## Boxes (percent)", "",
             "| | AP3D | AP3D@15 | AP3D@25 | AP3D@50 | AP3D near | AP3D medium | AP3D far | AR3D@100 | AP2D | AP2D@50 | AP2D@75 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    a3, a2 = m["AP3D"], m["AP2D"]
    lines.append(f"| overall | {_f(a3['AP'])} | {_f(a3['AP15'])} | {_f(a3['AP25'])} | {_f(a3['AP50'])} | "
                 f"{_f(a3['AP-near'])} | {_f(a3['AP-medium'])} | {_f(a3['AP-far'])} | {_f(a3['AR100'])} | "
                 f"{_f(a2['AP'])} | {_f(a2['AP50'])} | {_f(a2['AP75'])} |")
    for name, c3 in a3["per_category"].items():
        c2 = a2["per_category"][name]
        lines.append(f"| {name} ({c['per_category'][name]}) | {_f(c3['AP'])} | {_f(c3['AP15'])} | {_f(c3['AP25'])} | "
                     f"{_f(c3['AP50'])} | | | | {_f(c3['AR100'])} | {_f(c2['AP'])} | {_f(c2['AP50'])} | {_f(c2['AP75'])} |")
    me = m["mesh"]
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
    lines += ["", f"![precision / recall]({plot_name})", "", "## Protocol", ""]
    lines += [f"- **{k}**: {v}" for k, v in m["protocol"].items()]
    lines += ["- **sampling floor**: two independent 10,000-point samplings of one exact cuboid score Chamfer-L2 "
              "0.015-0.038, normal consistency ~0.979, F1@0.1 73-41, F1@0.3 100-99.2 (flat 3:2:1 box to cube; "
              "see README); differences below that are noise.", ""]
    return "\n".join(lines)


def plot_pr_curves(m: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from parcel3d.core.io.atomic import write_bytes_atomic
    import io

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    styles = {"normal box": "-", "damaged box": "--", "overall": ":"}
    for ax, mode in zip(axes, ("AP3D", "AP2D")):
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
