"""Analysis of releases and predictions (pure numpy/scipy/scikit-learn; never imports bpy).

box_iou        exact IoU of oriented 3D boxes (convex polyhedron intersection) and of 2D boxes
ap             the Omni3D / COCO average-precision protocol (matching, accumulation, summaries)
predictions    reading Cube R-CNN / Omni3D results files, with one-line errors
mesh_metrics   Mesh R-CNN's sampled mesh metrics (Chamfer-L2, normal consistency, F1@t) at gt-10
mesh_ap        Mesh AP (box match + F1@0.3 > 0.5) with VOC interpolation, as Mesh R-CNN
deformation    damage quantification: cuboid-surface deformation, DBSCAN regions, voxel difference
voxels         parity voxelisation of closed triangle meshes
patterns       release-level clustering of damage patterns
rectify        fixed-scale rectified images of box faces (side views) and their comparison
"""
