"""The scene model, free of Blender: scene files, their sampling into a SceneDescription, objects and the catalogue.

Submodules: spec (scene files -> sampled scenes), description (the sampled scene's dataclasses), camera,
water, floating, objects, and the catalogue package that builds assets/.
"""
