"""Conventions against hand-computed numbers: a known box in front of a known camera."""

import numpy as np
import pytest

from parcel3d.core.geometry import raster
from parcel3d.core.release import rle
from parcel3d.core.geometry.camera import intrinsics, look_at, orbit_position, project, world_to_omni
from parcel3d.core.geometry.cuboid_frame import box_frame, corners_object
from parcel3d.core.release.omni3d import annotation_record, tight_box


def test_hand_computed_camera_and_box():
    # Box 0.4 (x) by 0.2 (y) by 0.3 (z, up) at the origin; camera 5 m down -Y looking along +Y.
    R_obj, centre, dims = box_frame(np.eye(4), [0.4, 0.2, 0.3])
    assert dims == [0.2, 0.3, 0.4]                                   # [W, H, L]
    assert R_obj[:, 0].tolist() == [1, 0, 0]                         # x = L along world x
    assert R_obj[:, 1].tolist() == [0, 0, -1]                        # y = H, pointing down
    assert R_obj[:, 2].tolist() == [0, 1, 0]                         # z = W, right-handed
    cam = look_at([0, -5, 0], [0, 0, 0])
    R, t = world_to_omni(cam)
    # world (x, y, z) -> Omni3D (x, -z, y + 5): right, down, forward
    assert R @ np.array([1.0, 2.0, 3.0]) + t == pytest.approx([1.0, -3.0, 7.0])
    R_cam, c_cam = R @ R_obj, R @ centre + t
    assert R_cam == pytest.approx(np.eye(3)) and c_cam == pytest.approx([0, 0, 5])
    K = intrinsics(50, 640, 480)
    f = 50 / 36 * 640
    assert np.allclose(K, [[f, 0, 320], [0, f, 240], [0, 0, 1]])
    mask = np.zeros((480, 640), bool)
    mask[200:280, 280:360] = True
    ann = annotation_record(ann_id=1, image_id=1, category="normal box", K=K, width=640, height=480, R_cam=R_cam,
                            center_cam=c_cam, dimensions=dims, visible_mask=mask, unoccluded_pixels=6400 * 2,
                            depth_error=0.0, lidar_pts=6400, model_path="m.obj", voxel_path="m.binvox")
    # Omni3D corner order, x uses L, y uses H, z uses W
    L, H, W = 0.4, 0.3, 0.2
    expected = [[-L / 2, -H / 2, 5 - W / 2], [L / 2, -H / 2, 5 - W / 2], [L / 2, H / 2, 5 - W / 2],
                [-L / 2, H / 2, 5 - W / 2], [-L / 2, -H / 2, 5 + W / 2], [L / 2, -H / 2, 5 + W / 2],
                [L / 2, H / 2, 5 + W / 2], [-L / 2, H / 2, 5 + W / 2]]
    assert np.allclose(ann["bbox3D_cam"], expected)
    u0 = f * (-0.2) / 4.9 + 320
    assert ann["keypoints"][0] == pytest.approx(u0, abs=1e-3)
    assert ann["bbox2D_proj"] == pytest.approx([u0, f * -0.15 / 4.9 + 240, f * 0.2 / 4.9 + 320, f * 0.15 / 4.9 + 240])
    assert np.allclose(ann["model_R"], np.diag([-1, -1, 1]))
    assert ann["model_t"] == pytest.approx([0, 0, 5])
    assert ann["visibility"] == pytest.approx(0.5) and ann["truncation"] == 0.0
    assert ann["bbox2D_tight"] == [280, 200, 360, 280] and ann["bbox"] == [280, 200, 80, 80]
    assert rle.decode(ann["segmentation"]).sum() == 6400 == ann["area"]


def test_truncation_and_behind_camera():
    K = intrinsics(35, 100, 100)
    mask = np.zeros((100, 100), bool)
    ann = annotation_record(ann_id=1, image_id=1, category="damaged box", K=K, width=100, height=100,
                            R_cam=np.eye(3), center_cam=[0.8, 0, 2], dimensions=[0.5, 0.5, 0.5], visible_mask=mask,
                            unoccluded_pixels=0, depth_error=0.0, lidar_pts=0, model_path="m", voxel_path="v")
    x0, y0, x1, y1 = ann["bbox2D_proj"]
    inside = (min(x1, 100) - max(x0, 0)) * (min(y1, 100) - max(y0, 0))
    assert ann["truncation"] == pytest.approx(1 - inside / ((x1 - x0) * (y1 - y0)), abs=1e-6)
    assert 0 < ann["truncation"] < 1 and ann["bbox2D_tight"] == [-1, -1, -1, -1]
    behind = annotation_record(ann_id=1, image_id=1, category="normal box", K=K, width=100, height=100,
                               R_cam=np.eye(3), center_cam=[0, 0, 0.1], dimensions=[1, 1, 1], visible_mask=mask,
                               unoccluded_pixels=0, depth_error=0.0, lidar_pts=0, model_path="m", voxel_path="v")
    assert behind["behind_camera"] is True and behind["valid3D"] is False


def test_orbit_position_angles():
    p = orbit_position([1, 2, 3], elevation_deg=30, azimuth_deg=90, distance=2)
    assert p == pytest.approx([1, 2 + 2 * np.cos(np.radians(30)), 3 + 1])


def test_rasteriser_agrees_with_pil_polygons_and_plane_depth():
    K = intrinsics(40, 200, 150)
    # a tilted quad: depth varies across it, so perspective-correct interpolation matters
    quad = np.array([[-0.5, -0.3, 3.0], [0.6, -0.4, 4.0], [0.5, 0.5, 4.5], [-0.4, 0.4, 3.2]])
    tris = quad[[[0, 1, 2], [0, 2, 3]]]
    depth, ids = raster.rasterize(tris, np.array([7, 7]), K, 200, 150)
    # independent coverage: pixel centres on the inner side of all four edges of the convex quad
    uv = project(K, quad)
    px, py = np.meshgrid(np.arange(200) + 0.5, np.arange(150) + 0.5)
    sides = [(uv[(i + 1) % 4, 0] - uv[i, 0]) * (py - uv[i, 1]) - (uv[(i + 1) % 4, 1] - uv[i, 1]) * (px - uv[i, 0])
             for i in range(4)]
    expected = np.all([s > 0 for s in sides], axis=0) | np.all([s < 0 for s in sides], axis=0)
    ours = ids == 7
    assert (ours != expected).sum() <= 2  # only pixel centres exactly on the shared diagonal may differ
    assert abs(ours.sum() - 0.5 * abs(np.dot(uv[:, 0], np.roll(uv[:, 1], 1)) - np.dot(uv[:, 1], np.roll(uv[:, 0], 1)))) < 40
    # independent depth: intersect the pixel-centre rays with the quad's plane
    ys, xs = np.nonzero(ours)
    rays = np.linalg.inv(K) @ np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs)]).astype(float)
    n = np.cross(quad[1] - quad[0], quad[2] - quad[0])
    plane_z = (n @ quad[0]) / (n @ rays)  # ray = s * (x, y, 1): z = s
    # the two triangles are not coplanar exactly; compare where the first triangle covers
    first = (raster.rasterize(tris[:1], np.array([1]), K, 200, 150)[1] == 1)[ys, xs]
    assert np.abs(depth[ys, xs][first] - plane_z[first]).max() < 1e-4


def test_tight_box_is_pixel_edge_extent():
    m = np.zeros((10, 10), bool)
    m[2:5, 3:8] = True
    assert tight_box(m) == [3, 2, 8, 5]


def test_corners_object_extents():
    c = corners_object([0.2, 0.3, 0.4])
    assert np.ptp(c, axis=0) == pytest.approx([0.4, 0.3, 0.2])
