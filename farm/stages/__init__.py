"""Pipeline stages: catalog, variants, damage, textures, envmaps, plan."""
