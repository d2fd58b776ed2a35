"""SUMO driving conditions as Gymnasium envs: ``hcrmp/Overtaking-v0`` and friends.

``import hcrmp_data.sim`` registers the ids; ``make_env`` / ``make_vec_env`` are the short way in.
libsumo is imported only when an env starts its simulation (``sim/sumo.py``).
"""

from __future__ import annotations

from hcrmp_data.names import DENSITIES, SCENARIOS
from hcrmp_data.sim.registration import ENV_IDS, make_env, make_vec_env, register_envs

register_envs()

__all__ = ["DENSITIES", "ENV_IDS", "SCENARIOS", "make_env", "make_vec_env", "register_envs"]
