"""Every fixed tolerance, protocol constant and input limit of the pure core, in one place.

Values a user would tune per release (tries, gaps, voxel resolution, gates) are not here: they are
recipe keys (:mod:`parcel3d.core.config.recipe`). What is here is part of the tool's contract: numerical
epsilons, the protocols of the evaluators we follow (Omni3D, COCO, Mesh R-CNN), what a record must meet
to pass ``validate``, and how large an input may be. Lengths are metres unless stated.
"""

from __future__ import annotations

import numpy as np

# === numerical geometry ===================================================================================
#: Smallest triangle area (in the mesh's own units, m^2) still counted as a real face.
MIN_FACE_AREA = 1e-14

#: Largest |coordinate| (m) of a usable mesh: GSO scans are objects of centimetres to a metre or two,
#: centred near the origin; beyond this float maths (hulls, areas) overflows or the file is not a scan.
MAX_COORDINATE_M = 100.0

#: Smallest total surface area of a usable mesh (m^2): below this it is "zero-area".
MIN_MESH_AREA = 1e-10

#: Smallest OBB extent (m) along any axis for a mesh to be a solid worth scoring.
MIN_EXTENT = 1e-6

#: Absolute tolerance for "exact" geometry comparisons in tests and validation.
GEOMETRY_ATOL = 1e-9

# === input size limits (bytes unless stated) ==============================================================
#: Any single input file (meshes, textures, env maps) without a more specific limit.
MAX_FILE_BYTES = 2 << 30
#: A mesh file (GSO meshes are 1-30 MiB).
MAX_MESH_BYTES = 1 << 30
#: A JSON document (manifest, preset, catalog, registry, annotations).
MAX_JSON_BYTES = 256 << 20
#: A model's metadata.pbtxt (GSO's are ~1 kB; the text parser holds ~40x a file's size in memory).
MAX_METADATA_BYTES = 4 << 20
#: A spec file (JSON lines; ~5 kB a scene).
MAX_SPECS_BYTES = 4 << 30
#: An image's pixel count (an 8k x 8k texture); Pillow's decompression-bomb guard uses this too.
MAX_IMAGE_PIXELS = 8192 * 8192 * 2

# === record checks of `farm validate` (core/release/validate.py) =============================================
PROJ_TOL_PX = 0.5           # bbox2D_proj edges and keypoints vs our projection of bbox3D_cam
RECORD_ROTATION_TOL = 1e-6
CORNER_TOL_M = 1e-6
K_TOL = 1e-6                # annotation K [f, px, py] vs the image's 3x3 K (relative)
FRACTION_TOL = 1e-5         # truncation, visibility (records are rounded to 6 decimals)
UNOCCLUDED_REL_TOL = 0.05   # visible_pixels_unoccluded (Cycles, jittered) vs the GT mesh's silhouette at centres
UNOCCLUDED_PERIMETER_PX = 0.5   # ... plus this many pixels per silhouette boundary pixel
DEPTH_REL_TOL = 0.01        # median relative depth error over the mask
DEPTH_ERROR_ABS_TOL = 1e-6  # recorded depth_error vs recomputed (metres) ...
DEPTH_ERROR_REL_TOL = 1e-4  # ... plus this fraction of it
OFF_AXIS_QUANTILE = 0.75    # "off-axis" = the target pixels farthest from the principal point (this quantile)
OFF_AXIS_MIN_PIXELS = 20
OFF_AXIS_MIN_STRETCH = 0.004  # ray length / z - 1 needed on those pixels to tell ray length from z
CORNER_BLOCK = 0.06         # image-corner blocks (fraction of the width) where the floor's depth is checked
VOXEL_IOU_MIN = 0.9         # binvox vs our own voxelisation of the GT mesh
VOXEL_SUBRAYS = (-0.45, 0.0, 0.45)  # ray offsets within a voxel column (fractions of the pitch)
INTACT_FILL_TOL = 0.03      # intact GT mesh extents vs box dimensions (relative)
DAMAGED_INSIDE_TOL = 0.30   # crushed board bulges past its original box (core.geometry.cuboid.bulge; ~1.2x seen)
#: damage_mask.png: a damaged target's pixel is damaged where its surface lies farther than this from its cuboid.
DAMAGE_MASK_M = 0.003
DAMAGE_MASK_SAMPLES = 400    # damaged and undamaged mask pixels each that validate ray-casts on the GT mesh
DAMAGE_MASK_SLACK_M = 0.0005  # ... a pixel whose ray-cast distance is this near DAMAGE_MASK_M may go either way
DAMAGE_MASK_MAX_WRONG = 0.01  # ... the share of the others that may disagree (rays through triangle edges)

# === analysis: evaluation protocols, damage quantification, side views ==========================================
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
#: A category with fewer ground truths than this in the evaluated split gets a warning: its AP moves
#: in steps of 1 / n of recall and by a whole detection's worth of precision (1 ground truth: 0 or 100).
MIN_GT_PER_CATEGORY = 10

# Ground-truth ignore flags: Cube R-CNN's test-time filter settings (config.py TEST.*, tools/train_net.py).
IGNORE_VISIBILITY_MAX = 0.5      # visibility <= this -> ignored
IGNORE_TRUNCATION_MIN = 0.5      # truncation >= this -> ignored
IGNORE_MIN_HEIGHT_FRAC = 0.0625  # 2D box height <= this * image height -> ignored
IGNORE_MAX_HEIGHT_FRAC = 1.5     # 2D box height >= this * image height -> ignored
IGNORE_MAX_DEPTH = 1e8           # centre depth beyond this -> ignored
IGNORE_MAX_DEPTH_ERROR = 0.5     # depth_error above this -> ignored

#: A predicted R_cam / pose counts as a rotation when |R^T R - I| and |det R - 1| stay below this.
PREDICTION_ROTATION_TOL = 1e-3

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
#: A predicted polygon's coordinates may lie at most this many image sizes from the origin (pycocotools'
#: polygon rasteriser crashes the process on coordinates such as 1e15).
POLYGON_COORD_LIMIT = 100.0
