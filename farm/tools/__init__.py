"""Tools beside the pipeline: the sample pack, lookbook, benchmarks, the extension zip."""
