"""Exact 2-D geometry the env relies on instead of SUMO's own checks.

SUMO does not report every ego collision (SUMO-NOTES: a remote-controlled ego between lanes is
driven through), has no line-of-sight model and knows nothing of our parked cars, so collisions,
occlusion and road membership are computed here, vectorised with numpy over all nearby agents.

Conventions: world frame x east / y north in metres (SUMO's), headings in radians counter-clockwise
from +x. A box is (cx, cy, heading, half_length, half_width) around its centre.
"""

from __future__ import annotations

import bisect
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from hcrmp_data.errors import SimulationError
from hcrmp_data.sim import native

NO_LANE_END = 200.0  # distance reported when the current lane continues (m); also the cap


def box_overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Separating-axis test of two oriented boxes (cx, cy, heading, half_length, half_width).

    Plain Python: the env tests the ego against the one to three boxes within reach, where numpy's
    per-call overhead would cost more than the arithmetic. Touching boxes do not overlap.
    """
    ax, ay, ah, al, aw = a[0], a[1], a[2], a[3], a[4]
    bx, by, bh, bl, bw = b[0], b[1], b[2], b[3], b[4]
    ac, as_ = math.cos(ah), math.sin(ah)
    bc, bs = math.cos(bh), math.sin(bh)
    dx, dy = bx - ax, by - ay
    c_uu = abs(ac * bc + as_ * bs)  # |a.u . b.u| = |a.v . b.v|
    c_uv = abs(as_ * bc - ac * bs)  # |a.u . b.v| = |a.v . b.u|
    if abs(dx * ac + dy * as_) >= al + bl * c_uu + bw * c_uv:
        return False
    if abs(dy * ac - dx * as_) >= aw + bl * c_uv + bw * c_uu:
        return False
    if abs(dx * bc + dy * bs) >= bl + al * c_uu + aw * c_uv:
        return False
    return abs(dy * bc - dx * bs) < bw + al * c_uv + aw * c_uu


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """Corners [N, 4, 2] of boxes [N, 5], counter-clockwise from front-left."""
    c = np.cos(boxes[:, 2])[:, None]
    s = np.sin(boxes[:, 2])[:, None]
    lx = boxes[:, 3:4] * _CORNER_SIGNS[0]
    ly = boxes[:, 4:5] * _CORNER_SIGNS[1]
    return np.stack([boxes[:, 0:1] + lx * c - ly * s, boxes[:, 1:2] + lx * s + ly * c], axis=-1)


_CORNER_SIGNS = np.array([[1.0, -1.0, -1.0, 1.0], [1.0, 1.0, -1.0, -1.0]])
_SIGHT_POINTS_C = np.array([0.0, 1.0 + 1.0j, -1.0 + 1.0j, -1.0 - 1.0j, 1.0 - 1.0j])  # centre, corners


def visible_mask(eye: tuple[float, float], targets: np.ndarray, occluders: np.ndarray,
                 targets_lead_occluders: bool = False) -> np.ndarray:
    """Which target boxes the eye can see: any of a target's centre and four corners in clear view.

    A sight line is blocked when it crosses an occluder box (shrunk by 5 cm so that a grazing
    line does not count). With ``targets_lead_occluders`` the targets are the first rows of
    ``occluders`` and a target never hides itself. Returns a bool array [len(targets)].

    Segment-versus-box uses the separating-axis test with the box's two axes and the segment's
    normal, in each occluder's frame: a handful of array operations over [targets, 5, occluders].
    """
    n = len(targets)
    if n == 0:
        return np.zeros(0, dtype=bool)
    if len(occluders) == 0:
        return np.ones(n, dtype=bool)
    # complex numbers x + iy: a rotation is one multiplication, which halves the array operations
    eye_c = complex(eye[0], eye[1])
    centre_t = targets[:, 0] - eye[0] + 1j * (targets[:, 1] - eye[1])
    sight = (centre_t[:, None] + np.exp(1j * targets[:, 2])[:, None]
             * (targets[:, 3:4] * _SIGHT_POINTS_C.real + 1j * (targets[:, 4:5] * _SIGHT_POINTS_C.imag)))
    unrot = np.exp(-1j * occluders[:, 2])
    half_size = occluders[:, 3:5].T - 0.05  # shrunk so that a grazing line does not count
    hl, hw = half_size[0], half_size[1]
    eye_o = (eye_c - (occluders[:, 0] + 1j * occluders[:, 1])) * unrot  # the eye in each occluder's frame
    half = sight[..., None] * (0.5 * unrot)  # the segment's half-vector in each occluder's frame, [T, 5, O]
    mid = eye_o + half
    ahx = np.abs(half.real)
    ahy = np.abs(half.imag)
    blocked = np.abs(mid.real) <= hl + ahx
    blocked &= np.abs(mid.imag) <= hw + ahy
    blocked &= np.abs((mid.conj() * half).imag) <= hl * ahy + hw * ahx
    if targets_lead_occluders:
        own = np.arange(n)
        blocked[own, :, own] = False
    return ~blocked.any(2).all(1)


_SHRINK = 0.05  # m: visible_mask shrinks occluders so that a grazing sight line does not count
_SLACK = 1e-6  # m (m^2 for the third axis): margins nearer zero than this go to visible_mask itself
_GROW = 1e-6  # relative and absolute growth of the bounding circles and angles used to cull occluders
_GROW_ANGLE = 1e-9  # rad added to each side of a box's angular extent seen from the eye
SIGHT_MARGINS = (_SLACK, _SHRINK, _GROW)  # what the C sight-line kernel is handed (slack, shrink, grow)


def visible_targets(eye: tuple[float, float], boxes: Sequence[Sequence[float]], n_targets: int, *,
                    start: int = 0, enough: int | None = None) -> list[bool]:
    """``visible_mask(eye, boxes[:n_targets], boxes, targets_lead_occluders=True)[start:]``, bit for bit.
    With ``enough`` the list may stop early: at the target that makes ``enough`` visible.

    The C kernel (``_native.c``) answers when the package was built with it, else the plain-Python one
    (``visible_targets_py``); both leave margins within ``_SLACK`` to ``visible_mask``, so the answer is
    the same whichever runs.
    """
    kernels = native.c
    if kernels is None:
        return visible_targets_py(eye, boxes, n_targets, start=start, enough=enough)
    seen = kernels.visible_targets(eye[0], eye[1], boxes, n_targets, start, enough or 0, *SIGHT_MARGINS)
    if seen is None:  # too close to call: the numpy kernel decides
        return _visible_mask_rows(eye, boxes, n_targets)[start:]
    return seen


def visible_targets_py(eye: tuple[float, float], boxes: Sequence[Sequence[float]], n_targets: int, *,
                       start: int = 0, enough: int | None = None) -> list[bool]:
    """``visible_targets`` in plain Python, for installs without a C compiler (and the C kernel's tests).

    ``boxes`` are rows whose first five values are a box (more values are ignored). The same
    separating-axis test as ``visible_mask``, with shortcuts that cannot change its answer: a target is
    tested only against occluders whose bounding circle is nearer than its own far side and whose
    angular extent seen from the eye overlaps its own (from the box's corners at heading 0, which is all
    of SUMO's straight-road traffic, else from its bounding circle); a target stops at its first clear
    sight line and a sight line at its first blocker; boxes at heading 0 skip the rotation. Where a margin
    of the test is within ``_SLACK`` of zero, where two roundings of the same arithmetic could disagree,
    the question goes to ``visible_mask`` itself: the answer is always its answer.
    """
    ex, ey = eye
    hypot, atan2, asin = math.hypot, math.atan2, math.asin
    grow, tiny, pi, inf = 1.0 + _GROW, _GROW, math.pi, math.inf
    # per box: the bounding circle's reach (near, far) and angular interval (lo, hi) seen from the eye
    # (everything when the eye is inside it or the interval wraps round behind the eye), and the terms
    # of visible_mask's test (see _sees_target)
    culls = []
    spans = []
    tests = []
    wrapped = False  # some box's angles are two intervals, either side of the -x axis
    j = 0
    for b in boxes:
        rx = b[0] - ex
        ry = b[1] - ey
        d = hypot(rx, ry)
        r = hypot(b[3], b[4]) * grow + tiny
        h = b[2]
        x0 = rx - b[3]
        x1 = rx + b[3]
        y0 = ry - b[4]
        y1 = ry + b[4]
        wrap = None
        if h == 0.0 and (x0 > 0.0 or y0 > 0.0 or y1 < 0.0 or x1 < 0.0):  # the box's own extreme corners
            if x1 < 0.0 and y0 <= 0.0 <= y1:  # behind, across the -x axis: angles pi - f, f as if mirrored ahead
                f_lo = atan2(y0, -x1 if y0 < 0.0 else -x0)
                f_hi = atan2(y1, -x1 if y1 > 0.0 else -x0)
                lo, hi = pi - f_hi, inf
                wrap = (-inf, -pi - f_lo + _GROW_ANGLE)
            elif x0 > 0.0:  # ahead
                lo = atan2(y0, x0 if y0 < 0.0 else x1)
                hi = atan2(y1, x0 if y1 > 0.0 else x1)
            elif y0 > 0.0:  # left
                lo = atan2(y0 if x1 >= 0.0 else y1, x1)
                hi = atan2(y0 if x0 <= 0.0 else y1, x0)
            else:  # right
                lo = atan2(y1 if x0 <= 0.0 else y0, x0)
                hi = atan2(y1 if x1 >= 0.0 else y0, x1)
            lo -= _GROW_ANGLE
            hi += _GROW_ANGLE
        elif d > r:  # the bounding circle
            th = atan2(ry, rx)
            al = asin(r / d) * grow + tiny
            lo = th - al
            hi = th + al
            if lo < -pi or hi > pi:
                lo, hi = -inf, inf
        else:
            lo, hi = -inf, inf
        culls.append((d - r, lo, hi, j))
        if wrap is None:
            spans.append((lo, hi, d + r, None))
        else:
            culls.append((d - r, wrap[0], wrap[1], j))
            spans.append((lo, hi, d + r, wrap))
            wrapped = True
        a = b[3] - _SHRINK
        w = b[4] - _SHRINK
        if h == 0.0:
            tests.append((rx, ry, a, w, rx + rx, ry + ry, a + a, w + w, None))
        else:
            c, s = math.cos(h), math.sin(h)
            tests.append((rx, ry, a, w, 0.0, 0.0, 0.0, 0.0, (c, s, -(rx * c + ry * s), rx * s - ry * c)))
        j += 1
    culls.sort()
    nears = [c[0] for c in culls]
    out: list[bool] = []
    found = 0
    for t in range(start, n_targets):
        t_lo, t_hi, t_far, t_wrap = spans[t]
        nearer = culls[: bisect.bisect_right(nears, t_far)]
        cands = [j for _, lo, hi, j in nearer if lo <= t_hi and hi >= t_lo]
        if t_wrap is not None:
            w_lo, w_hi = t_wrap
            cands += [j for _, lo, hi, j in nearer if lo <= w_hi and hi >= w_lo]
        if wrapped and (t_wrap is not None or t_hi - t_lo > pi):  # both halves of a box can meet such a target
            cands = list(dict.fromkeys(cands))
        cands.remove(t)  # a target never hides itself
        if cands:
            seen = _sees_target(boxes[t], tests[t], [tests[j] for j in cands])
            if seen is None:
                return _visible_mask_rows(eye, boxes, n_targets)[start:]  # too close to call: the kernel decides
        else:
            seen = True
        out.append(seen)
        if seen:
            found += 1
            if found == enough:
                break
    return out


def _sees_target(box: Sequence[float], terms: tuple, occluders: list[tuple]) -> bool | None:
    """Whether a sight line from the eye (the origin) to the box's centre or one of its corners is clear
    of every occluder; None when a margin is too small to tell.

    ``terms`` are the box's own test terms: centre from the eye, then for each occluder (rx, ry, a, w,
    2 rx, 2 ry, 2 a, 2 w, rot): its centre from the eye, shrunk half sizes, and for a rotated box
    (cos, sin, the eye in its frame). visible_mask's three margins at heading 0 are, doubled,
    2a + |px| - |px - 2rx|, 2w + |py| - |py - 2ry| and a|py| + w|px| - |px ry - py rx|.
    """
    eps, neps, fabs = _SLACK, -_SLACK, abs
    tx, ty = terms[0], terms[1]
    points: tuple = ((tx, ty),)
    corners = True
    while points:
        for px, py in points:
            apx = fabs(px)
            apy = fabs(py)
            for o in occluders:
                rx, ry, a, w, rx2, ry2, a2, w2, rot = o
                if rot is None:
                    s3 = a * apy + w * apx - fabs(px * ry - py * rx)
                    if s3 < neps:
                        continue
                    s1 = a2 + apx - fabs(px - rx2)
                    if s1 < neps:
                        continue
                    s2 = w2 + apy - fabs(py - ry2)
                else:
                    c, s, eox, eoy = rot
                    hx = 0.5 * (px * c + py * s)
                    hy = 0.5 * (py * c - px * s)
                    mx = eox + hx
                    my = eoy + hy
                    s3 = a * fabs(hy) + w * fabs(hx) - fabs(mx * hy - my * hx)
                    if s3 < neps:
                        continue
                    s1 = a + fabs(hx) - fabs(mx)
                    if s1 < neps:
                        continue
                    s2 = w + fabs(hy) - fabs(my)
                if s2 < neps:
                    continue
                if s1 > eps and s2 > eps and s3 > eps:  # blocked: try this occluder first for the next line
                    if occluders[0] is not o:
                        occluders.remove(o)
                        occluders.insert(0, o)
                    break
                return None
            else:
                return True
        if not corners:
            return False
        corners = False
        hl, hw, h = box[3], box[4], box[2]
        if h == 0.0:
            points = ((tx + hl, ty + hw), (tx - hl, ty + hw), (tx - hl, ty - hw), (tx + hl, ty - hw))
        else:
            c, s = math.cos(h), math.sin(h)
            lc, ls, wc, ws = hl * c, hl * s, hw * c, hw * s
            points = ((tx + lc - ws, ty + ls + wc), (tx - lc - ws, ty - ls + wc), (tx - lc + ws, ty - ls - wc),
                      (tx + lc + ws, ty + ls - wc))
    return False


def _visible_mask_rows(eye: tuple[float, float], boxes: Sequence[Sequence[float]], n_targets: int) -> list[bool]:
    arr = np.array([b[:5] for b in boxes], dtype=np.float64).reshape(-1, 5)
    return visible_mask(eye, arr[:n_targets], arr, targets_lead_occluders=True).tolist()


@dataclass(frozen=True)
class LanePosition:
    """Where a point is relative to the nearest lane of the network."""

    lane_id: str
    edge_id: str
    index: int  # lane index on its edge, 0 = rightmost
    num_lanes: int  # lanes of that edge
    offset: float  # signed lateral offset from the lane centre (m, left positive)
    heading: float  # lane direction at that point (rad)
    distance: float  # unsigned distance to the centreline (m)
    to_lane_end: float  # distance to where the lane ends without continuation (m, capped)
    width: float


class RoadGeometry:
    """Lanes of a SUMO network as polylines, for on-road checks and lane-relative coordinates.

    Parsed once per network file from the .net.xml (no libsumo needed, so the parent process of a
    vector env can use it too). Internal junction lanes count as road for the on-road check.
    """

    def __init__(self, net_file: Path, exclude_edges: tuple[str, ...] = ("depot",)) -> None:
        try:
            root = ET.parse(net_file).getroot()
        except (ET.ParseError, OSError) as exc:
            raise SimulationError(f"cannot read network {net_file}: {exc}") from exc
        continues: set[str] = set()
        for con in root.iter("connection"):
            if not con.get("from", "").startswith(":"):
                continues.add(f"{con.get('from')}_{con.get('fromLane')}")
        p0, d, lane_of = [], [], []
        self.lanes: list[dict] = []
        for edge in root.iter("edge"):
            edge_id = edge.get("id", "")
            if edge_id in exclude_edges:
                continue
            internal = edge.get("function") == "internal"
            lanes = edge.findall("lane")
            for lane in lanes:
                shape = np.array([[float(v) for v in pt.split(",")] for pt in lane.get("shape", "").split()])
                if len(shape) < 2:
                    raise SimulationError(f"{net_file}: lane {lane.get('id')} has no shape")
                lane_id = lane.get("id", "")
                seg_len = np.linalg.norm(np.diff(shape, axis=0), axis=1)
                remaining = np.concatenate([np.cumsum(seg_len[::-1])[::-1], [0.0]])
                info = {
                    "id": lane_id,
                    "edge": edge_id,
                    "index": int(lane.get("index", "0")),
                    "num_lanes": len(lanes),
                    "width": float(lane.get("width", "3.2")),
                    "internal": internal,
                    "ends": (not internal) and lane_id not in continues,
                    "remaining": remaining,  # distance from each shape point to the lane's end
                    "shape": shape,
                    "first_segment": len(p0),
                }
                self.lanes.append(info)
                for k in range(len(shape) - 1):
                    p0.append(shape[k])
                    d.append(shape[k + 1] - shape[k])
                    lane_of.append(len(self.lanes) - 1)
        if not self.lanes:
            raise SimulationError(f"{net_file}: no lanes found")
        self._p0 = np.array(p0)
        self._d = np.array(d)
        self._len2 = np.maximum(np.einsum("ij,ij->i", self._d, self._d), 1e-12)
        self._lane_of = np.array(lane_of)
        self._half_width = np.array([self.lanes[i]["width"] / 2 for i in lane_of])
        self._external = np.array([not self.lanes[i]["internal"] for i in lane_of])
        self._segments = [
            (float(a[0]), float(a[1]), float(b[0]), float(b[1]), float(n2), float(h * h), bool(e))
            for a, b, n2, h, e in zip(self._p0, self._d, self._len2, self._half_width, self._external, strict=True)
        ]
        self._segment_array = np.array(self._segments, dtype=np.float64)  # the same rows, for the C kernel

    def locate(self, x: float, y: float) -> tuple[LanePosition, bool]:
        """The nearest non-internal lane to (x, y), and whether the point is on any lane's surface.

        The segment search runs in C when built (``native``), else ``nearest_segment_py``: the same answer.
        """
        kernels = native.c
        if kernels is None:
            best_k, best_d2, best_t, on_road = self.nearest_segment_py(x, y)
        else:
            best_k, best_d2, best_t, on_road = kernels.nearest_segment(self._segment_array, x, y)
        x0, y0, dx, dy, len2, _, _ = self._segments[best_k]
        lane = self.lanes[self._lane_of[best_k]]
        seg_len = math.sqrt(len2)
        cross = dx * (y - y0) - dy * (x - x0)  # > 0 when the point is left of the lane direction
        local = best_k - lane["first_segment"]
        along_rest = (1.0 - best_t) * seg_len + lane["remaining"][local + 1]
        to_end = min(along_rest, NO_LANE_END) if lane["ends"] else NO_LANE_END
        return (
            LanePosition(
                lane_id=lane["id"],
                edge_id=lane["edge"],
                index=lane["index"],
                num_lanes=lane["num_lanes"],
                offset=cross / seg_len,
                heading=math.atan2(dy, dx),
                distance=math.sqrt(best_d2),
                to_lane_end=to_end,
                width=lane["width"],
            ),
            on_road,
        )

    def nearest_segment_py(self, x: float, y: float) -> tuple[int, float, float, bool]:
        """(index, squared distance, projection 0..1) of the nearest non-internal segment, and whether any
        segment's surface holds the point. Plain Python over the few dozen segments of our networks."""
        best_k, best_d2, best_t = -1, math.inf, 0.0
        on_road = False
        for k, (x0, y0, dx, dy, len2, hw2, external) in enumerate(self._segments):
            rx = x - x0
            ry = y - y0
            t = (rx * dx + ry * dy) / len2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            cx = rx - t * dx
            cy = ry - t * dy
            d2 = cx * cx + cy * cy
            if d2 <= hw2:
                on_road = True
            if external and d2 < best_d2:
                best_k, best_d2, best_t = k, d2, t
        return best_k, best_d2, best_t, on_road

    def on_road_points(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Vectorised on-road test of many points (for the bird's-eye raster)."""
        rx = xs[:, None] - self._p0[:, 0]
        ry = ys[:, None] - self._p0[:, 1]
        t = np.clip((rx * self._d[:, 0] + ry * self._d[:, 1]) / self._len2, 0.0, 1.0)
        cx = rx - t * self._d[:, 0]
        cy = ry - t * self._d[:, 1]
        return np.any(cx * cx + cy * cy <= self._half_width**2, axis=1)

    def lane_point(self, lane_id: str, s: float) -> tuple[float, float, float]:
        """Point ``s`` metres along a lane's centreline, with the lane heading there."""
        for lane in self.lanes:
            if lane["id"] == lane_id:
                shape = lane["shape"]
                for a, b in zip(shape[:-1], shape[1:], strict=True):
                    seg = float(np.hypot(*(b - a)))
                    if s <= seg:
                        heading = math.atan2(b[1] - a[1], b[0] - a[0])
                        return (float(a[0] + (b[0] - a[0]) * s / seg), float(a[1] + (b[1] - a[1]) * s / seg),
                                heading)
                    s -= seg
                raise SimulationError(f"lane {lane_id} is shorter than the requested position")
        raise SimulationError(f"no lane {lane_id} in the network")

    def lane_center_y(self, edge_id: str, index: int) -> float:
        """y of a straight lane's centreline (our networks' lanes run along +x)."""
        for lane in self.lanes:
            if lane["edge"] == edge_id and lane["index"] == index:
                return float(self._p0[lane["first_segment"], 1])
        raise SimulationError(f"no lane {edge_id}_{index} in the network")


@lru_cache(maxsize=8)
def road_geometry(net_file: str) -> RoadGeometry:
    """Cached RoadGeometry per network file (static for the process lifetime)."""
    return RoadGeometry(Path(net_file))
