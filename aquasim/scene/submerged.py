"""Structure that spans the water column, fitted to the scene's floor depth as it is placed.

A pile and a mooring hang from the waterline: wherever a scene file puts them, their waterline stays at the
surface, and the part under water is stretched (never shrunk, for the pile) so that it reaches the floor.
Everything else is placed as its medium says (aquasim.scene.spec).
"""

from __future__ import annotations

from dataclasses import replace

from aquasim.scene.catalogue.submerged import MOORING_DEPTH_M, PILE_DEPTH_M
from aquasim.scene.description import SceneObject

#: Categories whose frame's origin is the waterline, with the depth their catalogue mesh reaches down to.
REACHING = {"mooring": MOORING_DEPTH_M, "pile": PILE_DEPTH_M}
#: How far a pile goes on into the floor: no gap shows at its foot on a relief.
PILE_FOOTING_M = 0.5


def fitted_to_depth(obj: SceneObject, floor_depth: float) -> SceneObject:
    """The object, a mooring or pile stretched below its waterline to the floor and moved onto the surface."""
    if obj.category not in REACHING:
        return obj
    reach = floor_depth if obj.category == "mooring" else max(REACHING["pile"], floor_depth + PILE_FOOTING_M)
    vertices = obj.vertices.copy()
    under = vertices[:, 2] < 0.0
    vertices[under, 2] *= reach / REACHING[obj.category]
    poses = obj.poses.copy()
    poses[:, 2, 3] = 0.0
    return replace(obj, vertices=vertices, poses=poses)
