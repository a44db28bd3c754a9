"""AquaSim: procedural water scenes rendered by Blender into datasets with exact real/virtual masks."""

__version__ = "0.1.0"
