"""An independent depth oracle for the tests: trimesh ray casts of a scene's GT mesh, not Blender."""

import numpy as np
import trimesh

from parcel3d.core.io.objio import read_obj


def ray_cast_z(folder, ann, xs, ys) -> np.ndarray:
    """(n,) z-depth (metres, camera frame) of pixels (xs, ys) hitting the GT ``model/model.obj``
    placed by the annotation's ``model_R`` / ``model_t``; NaN where a ray misses."""
    obj = read_obj(folder / "model" / "model.obj")
    R, t = np.asarray(ann["model_R"]), np.asarray(ann["model_t"])
    # model_R / model_t place the mesh as Parcel3D's released meshes are stored (x and y mirrored
    # against the Omni3D camera frame, as in the reference sample); mirror them back
    mesh = trimesh.Trimesh((obj.vertices @ R.T + t) * np.array([-1.0, -1.0, 1.0]), obj.faces, process=False)
    f, px, py = ann["K"]
    dirs = np.stack([(xs + 0.5 - px) / f, (ys + 0.5 - py) / f, np.ones(len(xs))], 1)
    loc, ray, _ = mesh.ray.intersects_location(np.zeros_like(dirs), dirs, multiple_hits=False)
    z = np.full(len(xs), np.nan)
    z[ray] = loc[:, 2]
    return z
