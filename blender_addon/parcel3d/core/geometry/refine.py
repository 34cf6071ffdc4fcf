"""Local refinement of a triangle mesh that keeps it conforming (red-green), so a closed surface
stays closed: the chosen triangles split in four, their neighbours in two where one edge was split.
"""

from __future__ import annotations

import numpy as np


def refine(faces: np.ndarray, chosen: np.ndarray, *attributes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Split the ``chosen`` triangles in four (edge midpoints) and close the refinement.

    A triangle with two split edges is split in four too (repeated until none is left), one with a
    single split edge in two; so no vertex ends on another triangle's edge (no T-junction), and a
    watertight, consistently oriented mesh stays both.

    Parameters
    ----------
    faces : (m, 3) int, vertex indices (counter-clockwise seen from outside)
    chosen : (m,) bool, the triangles to split
    attributes : (n, ...) float per-vertex arrays (positions, rest positions, UVs); a new vertex gets
        the mean of its edge's two ends in each

    Returns
    -------
    faces : (m', 3) int, then each attribute extended to (n', ...)
    """
    faces = np.asarray(faces, dtype=np.int64)
    chosen = np.asarray(chosen, bool).copy()
    n = len(attributes[0]) if attributes else int(faces.max()) + 1
    edges = np.sort(np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1), axis=2)  # (m, 3, 2)
    keys = edges[..., 0] * n + edges[..., 1]  # (m, 3) an id per undirected edge
    while True:
        split_keys = np.unique(keys[chosen])
        split = np.isin(keys, split_keys)  # (m, 3)
        promote = (split.sum(axis=1) >= 2) & ~chosen
        if not promote.any():
            break
        chosen |= promote
    midpoint = {int(k): n + i for i, k in enumerate(split_keys)}
    ends = np.stack([split_keys // n, split_keys % n], axis=1)
    arrays = [np.asarray(a) for a in attributes]
    out_attributes = tuple(np.concatenate([a, 0.5 * (a[ends[:, 0]] + a[ends[:, 1]])]) for a in arrays)
    out = [faces[~split.any(axis=1)]]
    for f, k, s in zip(faces[split.any(axis=1)], keys[split.any(axis=1)], split[split.any(axis=1)]):
        a, b, c = (int(x) for x in f)
        ab, bc, ca = (midpoint.get(int(x)) for x in k)
        if s.all():
            out.append(np.array([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]))
        elif s[0]:
            out.append(np.array([[a, ab, c], [ab, b, c]]))
        elif s[1]:
            out.append(np.array([[a, b, bc], [a, bc, c]]))
        else:
            out.append(np.array([[a, b, ca], [ca, b, c]]))
    return (np.concatenate(out).astype(np.int64),) + out_attributes
