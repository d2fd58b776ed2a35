"""What one env step reads from its agent rows: the boxes touching the ego, the sight-line candidates and
their occluders, the visible agents, and the agent features of the K nearest visible ones.

``agents_view`` is one call into the C kernel (``_native.c``) when built; ``agents_view_py`` is the same in
Python (the reference, and the path when the C kernel declines a sight line too close to call).
"""

from __future__ import annotations

import math

from hcrmp_data.sim import native, observation
from hcrmp_data.sim.geometry import SIGHT_MARGINS, box_overlap, visible_targets
from hcrmp_data.sim.scenarios import LANE_WIDTH

CONTACT_RADIUS = 9.5  # m from the eye: farther boxes cannot touch the ego (half-diagonals 2.9 + 5.3 m, eye 0.75 m)
KERNEL_CONSTANTS = (observation.SENSOR_RANGE, CONTACT_RADIUS, *SIGHT_MARGINS, LANE_WIDTH,
                    float(observation.KIND_PEDESTRIAN), float(observation.KIND_STATIC))  # what the C kernel reads

AgentsView = tuple[list[int], list[int], list[int], int, list[int], list[float], tuple[float, float, float] | None]


def agents_view(rows: list[tuple[float, ...]], eye: tuple[float, float], ego_box: tuple[float, ...],
                ego: tuple[float, ...], n_candidates: int, max_agents: int) -> AgentsView:
    """What one step's observation needs from its agent rows: ``(hits, candidates, occluders, n_seen,
    visible_rows, features, lead)``, all row indices in the orders of ``agents_view_py``.

    One call into the C kernel when built (``native``), else (or when a sight line is too close to call
    there) ``agents_view_py``: the same lists and floats, bit for bit.
    """
    kernels = native.c
    if kernels is not None:
        view = kernels.agents_view(rows, eye[0], eye[1], ego_box, ego, n_candidates, max_agents, math.hypot,
                                   KERNEL_CONSTANTS)
        if view is not None:
            return view
    return agents_view_py(rows, eye, ego_box, ego, n_candidates, max_agents)


def agents_view_py(rows: list[tuple[float, ...]], eye: tuple[float, float], ego_box: tuple[float, ...],
                   ego: tuple[float, ...], n_candidates: int, max_agents: int) -> AgentsView:
    """``agents_view`` in Python: the boxes that touch the ego (``hits``, row order); the ``n_candidates``
    nearest rows in sensor range and the ``occluders`` their sight lines are tested against (see ``nearby``);
    how many candidates were decided (``n_seen``: up to the one that makes ``max_agents`` visible) and the
    visible ones among them; the agent features of the first ``max_agents`` visible rows and their lead."""
    candidates, occluders, contacts = nearby(rows, eye[0], eye[1], n_candidates)
    hits = [i for i in contacts if box_overlap(ego_box, rows[i])]
    visible_rows: list[int] = []
    n_seen = 0
    if candidates:
        seen = visible_targets(eye, [rows[i] for i in occluders], len(candidates), enough=max_agents)
        visible_rows = [i for i, v in zip(candidates, seen, strict=False) if v]
        n_seen = len(seen)
    feats, lead = observation.agent_features(*ego, [rows[i] for i in visible_rows[:max_agents]])
    return hits, candidates, occluders, n_seen, visible_rows, feats, lead


def nearby(rows: list[tuple[float, ...]], eye_x: float, eye_y: float, n_candidates: int
           ) -> tuple[list[int], list[int], list[int]]:
    """Row indices of the agents within sensor range of the eye: the ``n_candidates`` nearest (by distance,
    then row), the occluders their sight lines are tested against (the candidates, then the farther rows
    whose near end is within the farthest candidate's distance) and, in row order, those near enough to
    touch the ego."""
    in_range: list[tuple[float, int]] = []
    contacts: list[int] = []
    hypot, sensor_range = math.hypot, observation.SENSOR_RANGE
    i = 0
    for r in rows:
        d = hypot(r[0] - eye_x, r[1] - eye_y)
        if d <= sensor_range:
            in_range.append((d, i))
            if d < CONTACT_RADIUS:
                contacts.append(i)
        i += 1
    in_range.sort()
    if not in_range:
        return [], [], contacts
    candidates = [i for _, i in in_range[:n_candidates]]
    reach = in_range[len(candidates) - 1][0]
    occluders = candidates + [i for d, i in in_range[len(candidates):] if d - rows[i][3] <= reach]
    return candidates, occluders, contacts
