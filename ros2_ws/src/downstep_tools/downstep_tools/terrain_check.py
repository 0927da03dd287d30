"""Would the bridge accept this downstep? Its own rules, asked before anything is sent.

`bridge_refusal` puts the request to a fresh `cassie_mujoco_bridge.terrain.Terrain` (pure
Python, no MuJoCo) with the terrain parameters of the bridge's installed parameter file, so the
run script and inject_downstep.py refuse exactly what the bridge would (kind, depth within
[0, max_depth_m], a finite length within [min_length_m, ground_half_length_m], 0/NaN for one
step or inf for a curb) without a copy of its rules. A fresh terrain has no event under way,
and the section is placed automatically (x_start NaN): what depends on the robot's state at
the time (an event under way, an explicit x_start too close to a foot) is the bridge's to say.
"""

from __future__ import annotations

import math

KIND_VALUES = {'planned': 0, 'unplanned': 1}  # downstep_msgs/DownstepEvent.KIND_*


def bridge_terrain_params():
    """The bridge's TerrainParams: those of its installed bridge.yaml (the file a run starts it
    with), else the defaults."""
    from cassie_mujoco_bridge.params import BridgeParams, TerrainParams

    from downstep_tools import graph

    try:
        return BridgeParams.from_yaml(graph.params_file('bridge_node')).terrain
    except (OSError, LookupError, ValueError):  # not installed (a source checkout)
        return TerrainParams()


def bridge_refusal(kind: str, depth_m: float, length_m: float | None = None, params=None):
    """Why the bridge would reject this downstep on its terrain (`Terrain.request`), or None.

    length_m None or NaN: one step (the bridge's default_length_m).
    """
    from cassie_mujoco_bridge.terrain import DownstepRequest, FootState, Terrain

    terrain = Terrain(
        params or bridge_terrain_params(), foot_half_extent_m=0.1, foot_radius_m=0.02
    )
    request = DownstepRequest(
        kind=KIND_VALUES.get(kind, -1),
        depth_m=float(depth_m),
        length_m=math.nan if length_m is None else float(length_m),
        x_start_m=math.nan,
    )
    standing = FootState(0.0, 0.02, True)
    decision = terrain.request(request, (standing, standing), 0.0)
    return None if decision.accepted else decision.reason


def min_length_m(params=None) -> float:
    """The bridge's shortest finite section [m] (terrain.min_length_m)."""
    return (params or bridge_terrain_params()).min_length_m
