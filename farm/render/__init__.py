"""Rendering: the persistent worker, the local pool, the Ray backend, the Blender entry."""
