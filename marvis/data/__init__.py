"""The dataset on disk as network inputs: the manifest, per-sample features, samples."""
