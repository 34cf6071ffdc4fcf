"""Numerical tolerances, in one place instead of magic epsilons scattered around."""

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
