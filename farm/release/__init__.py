"""Release: merge, validate, preview, stats, datasheet, checksums."""
