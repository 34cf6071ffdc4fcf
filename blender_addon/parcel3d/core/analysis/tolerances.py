"""Tolerances and protocol constants of the analysis package, in one place (no magic epsilons).

Protocol values follow the sources they name; tolerances are in metres unless stated.
"""

from __future__ import annotations

import numpy as np

# --- Omni3D evaluation protocol (cubercnn/evaluation/omni3d_evaluation.py, Omni3DParams) --------------
#: 3D IoU thresholds 0.05:0.05:0.50 (np.linspace, as Omni3D: arange overshoots).
IOU_THRESHOLDS_3D = np.linspace(0.05, 0.5, 10)
#: 2D IoU thresholds 0.50:0.05:0.95 (Omni3D's 2D mode keeps COCO's).
IOU_THRESHOLDS_2D = np.linspace(0.5, 0.95, 10)
#: 101 recall points 0:0.01:1.
RECALL_POINTS = np.linspace(0.0, 1.0, 101)
#: Detections per image considered (COCO's maxDets; AP uses the last).
MAX_DETS = (1, 10, 100)
#: Depth ranges of AP3D (metres, box centre z): all, near, medium, far.
DEPTH_RANGES = (("all", 0.0, 1e5), ("near", 0.0, 10.0), ("medium", 10.0, 35.0), ("far", 35.0, 1e5))
#: Area ranges of AP2D (pixels^2): all, small, medium, large.
AREA_RANGES = (("all", 0.0, 1e10), ("small", 0.0, 32.0 ** 2), ("medium", 32.0 ** 2, 96.0 ** 2),
               ("large", 96.0 ** 2, 1e10))
#: Thresholds reported as AP3D@15/25/50 and AP2D@50/75/95.
REPORTED_3D = (0.15, 0.25, 0.50)
REPORTED_2D = (0.50, 0.75, 0.95)
#: COCO's guard: a match needs IoU >= min(t, 1 - MATCH_IOU_CAP_EPS).
MATCH_IOU_CAP_EPS = 1e-10

# Ground-truth ignore flags: Cube R-CNN's test-time filter settings (config.py TEST.*, tools/train_net.py).
IGNORE_VISIBILITY_MAX = 0.5      # visibility <= this -> ignored
IGNORE_TRUNCATION_MIN = 0.5      # truncation >= this -> ignored
IGNORE_MIN_HEIGHT_FRAC = 0.0625  # 2D box height <= this * image height -> ignored
IGNORE_MAX_HEIGHT_FRAC = 1.5     # 2D box height >= this * image height -> ignored
IGNORE_MAX_DEPTH = 1e8           # centre depth beyond this -> ignored
IGNORE_MAX_DEPTH_ERROR = 0.5     # depth_error above this -> ignored

#: A predicted R_cam / pose counts as a rotation when |R^T R - I| and |det R - 1| stay below this.
ROTATION_TOL = 1e-3

# --- box validity (Omni3D's box3d_overlap: invalid predicted boxes get IoU 0) --------------------------
#: A box face is planar when its fourth corner lies within this distance of the plane of the others,
#: relative to the box's longest edge (Omni3D uses 1e-4 absolute on unit-normalised normals).
COPLANAR_REL_TOL = 1e-4
#: Smallest box volume (m^3) still treated as a solid.
MIN_BOX_VOLUME = 1e-12
#: Chebyshev radius (relative to the smaller box's shortest edge) below which an intersection is empty.
EMPTY_INTERSECTION_REL = 1e-9

# --- Mesh R-CNN mesh metrics (meshrcnn/utils/metrics.py) ------------------------------------------------
MESH_SAMPLES = 10_000
GT_SCALE_LONGEST_EDGE = 10.0          # "gt-10"
F1_THRESHOLDS = (0.1, 0.2, 0.3, 0.4, 0.5)
F1_EPS = 1e-8                          # Mesh R-CNN's eps in F1 = 2PR / (P + R + eps)
MESH_AP_F1_THRESHOLD = 0.3             # F1@0.3 ...
MESH_AP_F1_MIN = 0.5                   # ... > 0.5 (as a fraction) makes a true positive
MESH_AP_BOX_IOU = 0.5                  # and the 2D box IoU must exceed this (Mesh R-CNN's box match)

# --- damage quantification -------------------------------------------------------------------------------
CUBOID_SAMPLES = 10_000                # samples of the original cuboid surface
DEFORMED_MIN_REL = 0.02                # a sample is deformed when its distance > this * longest edge ...
DEFORMED_MIN_ABS = 0.003               # ... and > this many metres
DBSCAN_EPS_SPACINGS = 3.0              # DBSCAN radius in sample spacings (sqrt(area / samples))
DBSCAN_MIN_SAMPLES = 8
REGION_MIN_SAMPLES = 25                # smaller clusters are reported as noise
VOXEL_RESOLUTION = 64                  # voxels along the cuboid's longest edge
#: Cell-centre offsets of the voxel grid along x, y, z (fractions of a cell, mutually irrational-ish):
#: keep centres off axis-aligned planes (the cuboid's faces) and the rays off the diagonal edges of
#: regularly tessellated meshes, where a ray through a shared edge would count two crossings.
VOXEL_GRID_JITTER = (0.1234567891, 0.3819660113, 0.2718281828)

# --- side views ---------------------------------------------------------------------------------------------
PX_PER_CM = 4.0                        # rectified face scale
MIN_FACE_COS = 0.15                    # a face is visible when cos(normal, view ray) exceeds this (~81 deg)
MIN_FACE_VALID = 0.05                  # faces with fewer valid pixels than this fraction are dropped
CHANGE_THRESHOLD = 1.0                 # per-pixel change (in normalised colour std units) counted as changed
CHANGE_BLUR_PX = 1                     # box blur radius before differencing (resampling noise)
