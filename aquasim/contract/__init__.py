"""The dataset contract on disk: where a frame's files live, splits, the manifest (and its JSON Schema,
manifest.schema.json), and atomic writes.

The lowest layer of aquasim: everything else writes through it, nothing in it knows scenes or Blender.
"""
