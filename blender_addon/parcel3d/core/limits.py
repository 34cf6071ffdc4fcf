"""Size limits of what the pipeline reads, in one place (bytes unless stated)."""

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
