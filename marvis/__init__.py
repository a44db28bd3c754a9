"""MARVIS: segmentation of real and virtual image regions from motion and stereo geometry."""

__version__ = "0.1.0"
