"""Lane polylines of a scenario's network: centrelines and the two edges of every lane."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class Lane:
    """One lane: its id, whether it is a junction-internal lane, and three polylines ((n, 2) arrays)."""

    lane_id: str
    internal: bool
    width: float
    centre: np.ndarray
    left: np.ndarray
    right: np.ndarray


def offset_polyline(points: np.ndarray, distance: float) -> np.ndarray:
    """The polyline moved ``distance`` metres to its left (negative: right), mitred at the vertices."""
    seg = np.diff(points, axis=0)
    seg /= np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-9)
    normals = np.stack([-seg[:, 1], seg[:, 0]], axis=1)  # left normal of each segment
    vertex = np.vstack([normals[:1], normals[:-1] + normals[1:], normals[-1:]])
    vertex /= np.maximum(np.linalg.norm(vertex, axis=1, keepdims=True), 1e-9)
    # mitre: keep the offset distance perpendicular to both adjoining segments
    cos_half = np.ones(len(points))
    if len(points) > 2:
        cos_half[1:-1] = np.clip(np.einsum("ij,ij->i", vertex[1:-1], normals[:-1]), 0.2, 1.0)
    return points + vertex * (distance / cos_half)[:, None]


@lru_cache(maxsize=8)
def scenario_lanes(scenario: str) -> tuple[Lane, ...]:
    """Every lane of the scenario's shipped network (read from its .net.xml, no SUMO needed)."""
    from hcrmp_data.export.episodes import net_file
    from hcrmp_data.sim.geometry import RoadGeometry

    geometry = RoadGeometry(net_file(scenario))
    out = []
    for lane in geometry.lanes:
        shape = np.asarray(lane["shape"], dtype=float)
        half = lane["width"] / 2.0
        out.append(Lane(lane["id"], bool(lane["internal"]), float(lane["width"]), shape,
                        offset_polyline(shape, half), offset_polyline(shape, -half)))
    return tuple(out)
