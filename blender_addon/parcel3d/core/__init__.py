"""Pure-Python core of the Parcel3D factory.

Everything here runs with numpy, scipy, trimesh and manifold3d only; it never imports
``bpy``, ``mathutils`` or ``bmesh`` (tests/test_core_without_blender.py proves it), so the
farm, the tests and the Blender add-on share one implementation.
"""
