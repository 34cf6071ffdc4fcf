"""Functions that touch Blender (bpy): import, classify, variants. No operators here.

Each function is called both by the add-on's operators and by farm workers, so the GUI and
the farm share one implementation.
"""
