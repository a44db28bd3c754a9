"""From a sampled scene to files: render settings, the render job, pass decoding, image noise.

Only the blender subpackage imports bpy; the rest of this layer is plain Python and numpy.
"""
