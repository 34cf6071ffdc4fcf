"""Release-level damage patterns: cluster the damaged parcels by how they are damaged.

Each parcel becomes a small feature vector that does not depend on how its box frame happens to be
labelled (which face is +x): volume loss, deformed area fraction, depth relative to the box size,
number of regions, and where the deformation sits (share of deformed area on faces, edges, corners
and its spread over the six faces). Features are standardised and clustered with k-means
(scikit-learn), k chosen by the silhouette score among 2 .. min(6, n - 1); fewer than 3 parcels make
one cluster. Each cluster is named after its dominant trait.
"""

from __future__ import annotations

import numpy as np

FEATURES = ("volume_loss", "deformed_fraction", "depth_rel", "regions", "face_share", "edge_share",
            "corner_share", "faces_touched")


def features(record: dict) -> np.ndarray:
    """(len(FEATURES),) float of one :func:`deformation.quantify` record."""
    e = np.asarray(record["extents_m"], float)
    regions = record["regions"]
    area = sum(r["area_m2"] for r in regions) or 1.0
    share = {k: sum(r["area_m2"] for r in regions if r["location"] == k) / area for k in ("face", "edge", "corner")}
    touched = {f for r in regions for f, s in r["faces"].items() if s >= 0.1}
    return np.array([
        1.0 - record["volume_ratio"],
        record["deformed_fraction"],
        record["deformation_max_m"] / float(e.max()),
        float(len(regions)),
        share["face"] if regions else 0.0,
        share["edge"] if regions else 0.0,
        share["corner"] if regions else 0.0,
        float(len(touched)),
    ])


#: Grid cells per face edge of a deformation signature (6 x GRID x GRID points on the box).
SIGNATURE_GRID = 4


def _signature_points(extents) -> np.ndarray:
    """(6 * g * g, 3) points on the box surface: a g x g grid of cell centres on each face, faces in
    the order +x, -x, +y, -y, +z, -z, each grid in (u, v) order of the face's two other axes."""
    e = np.asarray(extents, float)
    g = SIGNATURE_GRID
    uv = (np.arange(g) + 0.5) / g - 0.5
    out = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            b, c = (axis + 1) % 3, (axis + 2) % 3
            for u in uv:
                for v in uv:
                    p = np.zeros(3)
                    p[axis], p[b], p[c] = sign * e[axis] / 2, u * e[b], v * e[c]
                    out.append(p)
    return np.asarray(out)


def _reflections() -> list[np.ndarray]:
    """For each of the box's 8 mirror symmetries (axis sign flips), the permutation of the signature
    points it maps onto each other (a dented +x corner and a dented -x corner are one pattern)."""
    pts = _signature_points([1.0, 1.3, 1.7])
    out = []
    for flips in np.ndindex(2, 2, 2):
        mirrored = pts * np.where(np.array(flips) == 1, -1.0, 1.0)
        d = np.linalg.norm(mirrored[:, None, :] - pts[None, :, :], axis=-1)
        out.append(np.argmin(d, axis=1))
    return out


def signature(vertices: np.ndarray, faces: np.ndarray, extents) -> np.ndarray:
    """(6 * g * g,) the deformation signature of a damaged mesh in its box frame: at a grid of points
    on the original box's surface, the distance to the damaged surface over the mean half-edge.
    Where and how much the box is dented, comparable across box sizes."""
    from .proximity import closest_points

    e = np.asarray(extents, float)
    dist, _, _ = closest_points(_signature_points(e), np.asarray(vertices, float), np.asarray(faces))
    return dist / float(e.mean() / 2)


def spread(signatures: list) -> float:
    """The diversity of a set of damaged parcels: the mean pairwise distance between their
    :func:`signature` vectors, each pair compared in the best of the box's 8 mirror poses (RMS over
    the points); 0.0 for fewer than two. One dent family stays tight however many it holds."""
    if len(signatures) < 2:
        return 0.0
    S = np.asarray(signatures, float)
    mirrored = [S[:, perm] for perm in _reflections()]
    total = 0.0
    for i in range(len(S)):  # a row at a time: (n, points) per pose, not (n, n, points)
        total += np.min([np.sqrt(((m - S[i]) ** 2).mean(-1)) for m in mirrored], axis=0).sum()
    n = len(S)
    return float(total / (n * (n - 1)))


def _name(centre: np.ndarray, overall: np.ndarray, spread: np.ndarray) -> str:
    z = (centre - overall) / np.where(spread > 0, spread, 1.0)
    location = ("face", "edge", "corner")[int(np.argmax(centre[4:7]))]
    severity = "deep" if z[2] > 0.5 else "shallow" if z[2] < -0.5 else "moderate"
    extent = "widespread" if z[1] > 0.5 else "local" if z[1] < -0.5 else ""
    return " ".join(w for w in (severity, extent, f"{location} damage") if w)


def cluster(records: list[dict], seed: int = 0) -> dict:
    """Cluster damage records.

    Returns
    -------
    ``{"k", "labels": [int per record], "silhouette", "clusters": [{"id", "name", "size", "centre": {...}}],
    "features": FEATURES}``
    """
    X = np.array([features(r) for r in records]) if records else np.zeros((0, len(FEATURES)))
    n = len(X)
    mean, std = (X.mean(axis=0), X.std(axis=0)) if n else (np.zeros(len(FEATURES)), np.ones(len(FEATURES)))
    if n < 3:
        labels, k, sil = np.zeros(n, int), 1 if n else 0, float("nan")
    else:
        from sklearn.cluster import KMeans
        from sklearn.metrics import silhouette_score

        Z = (X - mean) / np.where(std > 0, std, 1.0)
        best = None
        for kk in range(2, min(6, n - 1) + 1):
            lab = KMeans(n_clusters=kk, n_init=10, random_state=seed).fit_predict(Z)
            if len(set(lab)) < 2:
                continue
            s = float(silhouette_score(Z, lab))
            if best is None or s > best[0] + 1e-12:
                best = (s, kk, lab)
        if best is None:
            labels, k, sil = np.zeros(n, int), 1, float("nan")
        else:
            sil, k, labels = best
    clusters = []
    for c in range(k):
        members = X[labels == c]
        centre = members.mean(axis=0)
        clusters.append({"id": c, "name": _name(centre, mean, std), "size": int(len(members)),
                         "centre": {f: round(float(v), 6) for f, v in zip(FEATURES, centre)}})
    return {"k": int(k), "labels": [int(v) for v in labels], "silhouette": sil, "clusters": clusters,
            "features": list(FEATURES)}


#: A signature whose RMS is below this (over the mean half-edge: 0.5%) has no shape damage to compare:
#: surface marks alone, or a dent too shallow to have a pattern.
PATTERN_MIN_RMS = 0.005


def pattern_spread(signatures: list) -> tuple[float, int]:
    """The diversity of *where and how* the parcels are damaged, whatever how much: :func:`spread` of
    the signatures each scaled to unit RMS, so a small dent on a corner and a deep crush of a face
    differ by their place and shape, and two sizes of one dent are one pattern. Signatures below
    :data:`PATTERN_MIN_RMS` are left out; returns ``(spread, how many were compared)``."""
    S = np.asarray(signatures, float).reshape(len(signatures), -1) if len(signatures) else np.zeros((0, 0))
    rms = np.sqrt((S ** 2).mean(axis=1)) if len(S) else np.zeros(0)
    keep = S[rms >= PATTERN_MIN_RMS] / rms[rms >= PATTERN_MIN_RMS, None]
    return spread(list(keep)), int(len(keep))
