"""A straightforward per-step, per-object Python scorer: the same checks as ``metrics`` written as plain loops.

It is the peer for ``bench/scoring.py`` and a cross-check in the tests (both must agree on every sub-metric).
No numpy vectorisation on purpose: one proposal, one step, one object, one polygon edge at a time.
"""

from __future__ import annotations

import math

from evalkit.core import constants as C
from evalkit.core.types import StateIndex as S


def _corners(cx, cy, h, length, width):
    c, s = math.cos(h), math.sin(h)
    out = []
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        dx, dy = sx * length / 2, sy * width / 2
        out.append((cx + c * dx - s * dy, cy + s * dx + c * dy))
    return out


def _ego(state):
    h = state[S.HEADING]
    cx = state[S.X] + C.EGO_REAR_AXLE_TO_CENTER_M * math.cos(h)
    cy = state[S.Y] + C.EGO_REAR_AXLE_TO_CENTER_M * math.sin(h)
    return _corners(cx, cy, h, C.EGO_LENGTH_M, C.EGO_WIDTH_M), (cx, cy)


def _sat(a, b):
    for poly in (a, b):
        for i in range(4):
            x0, y0 = poly[i]
            x1, y1 = poly[(i + 1) % 4]
            nx, ny = -(y1 - y0), x1 - x0
            pa = [nx * x + ny * y for x, y in a]
            pb = [nx * x + ny * y for x, y in b]
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True


def _inside_strict(px, py, ring):
    inside, n = False, len(ring)
    for i in range(n):
        x0, y0 = ring[i]
        x1, y1 = ring[(i + 1) % n]
        ex, ey = x1 - x0, y1 - y0
        length = math.hypot(ex, ey)
        dot = (px - x0) * ex + (py - y0) * ey
        if abs(ex * (py - y0) - ey * (px - x0)) <= 1e-9 * max(length, 1.0) and -1e-9 <= dot <= length * length + 1e-9:
            return False
        if (y0 > py) != (y1 > py) and px < x0 + (py - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _inside_closed_convex(px, py, quad):
    signs = []
    for i in range(4):
        x0, y0 = quad[i]
        x1, y1 = quad[(i + 1) % 4]
        signs.append((x1 - x0) * (py - y0) - (y1 - y0) * (px - x0))
    return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)


def _orient(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _seg_touch(p0, p1, q0, q1):
    o1, o2, o3, o4 = _orient(p0, p1, q0), _orient(p0, p1, q1), _orient(q0, q1, p0), _orient(q0, q1, p1)
    if o1 == 0 and o2 == 0 and o3 == 0 and o4 == 0:
        return max(min(p0[0], p1[0]), min(q0[0], q1[0])) <= min(max(p0[0], p1[0]), max(q0[0], q1[0])) and max(
            min(p0[1], p1[1]), min(q0[1], q1[1])
        ) <= min(max(p0[1], p1[1]), max(q0[1], q1[1]))
    return o1 * o2 <= 0 and o3 * o4 <= 0


def _seg_box(p0, p1, quad):
    if _inside_closed_convex(*p0, quad) or _inside_closed_convex(*p1, quad):
        return True
    return any(_seg_touch(p0, p1, quad[i], quad[(i + 1) % 4]) for i in range(4))


def _box_ring(quad, ring):
    if any(_inside_closed_convex(x, y, quad) for x, y in ring):
        return True
    import numpy as np

    from evalkit.core.geometry import points_in_polygon

    if points_in_polygon(np.array(quad), np.array(ring)).any():
        return True
    n = len(ring)
    return any(_seg_touch(quad[i], quad[(i + 1) % 4], ring[j], ring[(j + 1) % n]) for i in range(4) for j in range(n))


def _angle(state, x, y):
    a = math.atan2(y - state[S.Y], x - state[S.X]) - state[S.HEADING]
    return abs(math.atan2(math.sin(a), math.cos(a)))


def _dist_polyline(px, py, line):
    best = math.inf
    for i in range(len(line) - 1):
        ax, ay = line[i]
        bx, by = line[i + 1]
        ex, ey = bx - ax, by - ay
        t = max(0.0, min(1.0, ((px - ax) * ex + (py - ay) * ey) / max(ex * ex + ey * ey, 1e-12)))
        best = min(best, math.hypot(px - ax - t * ex, py - ay - t * ey))
    return best


def reference_scores(states, layers, obs) -> dict[str, float]:
    """NC, DAC, DDC, TLC, TTC, LK of one proposal (41, 11) as plain loops."""
    states = states.tolist()
    lane_rings = [r.tolist() for r in layers.lane_rings]
    route_rings = [r.tolist() for r, on in zip(layers.lane_rings, layers.lane_on_route) if on]
    drivable = [r.tolist() for r in layers.drivable_rings]
    inter = [r.tolist() for r in layers.intersection_rings]
    centerline = layers.centerline.tolist()
    n_obj, steps = len(obs.ids), len(states)
    ox, oy, oh, valid = obs.x.tolist(), obs.y.tolist(), obs.heading.tolist(), obs.valid.tolist()
    length, width = obs.length_m.tolist(), obs.width_m.tolist()
    agent = obs.is_agent.tolist()
    first_speed = obs.first_seen_speed().tolist()

    ego, ml, nda, onc, c_inter, r_inter = [], [], [], [], [], []
    for st in states:
        corners, center = _ego(st)
        ego.append((corners, center))
        touched, holds_all = 0, False
        for ring in lane_rings:
            ins = [_inside_strict(x, y, ring) for x, y in corners]
            touched += any(ins)
            holds_all |= all(ins)
        ml.append(touched > 1 and not holds_all)
        nda.append(not all(any(_inside_strict(x, y, r) for r in drivable) for x, y in corners))
        onc.append(not any(_inside_strict(*center, r) for r in route_rings))
        c_inter.append(any(_inside_strict(*center, r) for r in inter))
        r_inter.append(any(_inside_strict(st[S.X], st[S.Y], r) for r in inter))

    # NC
    nc, ignore = 1.0, set()
    for t in range(steps):
        for n in range(n_obj):
            if not valid[n][t] or n in ignore:
                continue
            box = _corners(ox[n][t], oy[n][t], oh[n][t], length[n], width[n])
            if not _sat(ego[t][0], box):
                continue
            st = states[t]
            if math.hypot(st[S.VELOCITY_X], st[S.VELOCITY_Y]) <= 0.05:
                at_fault = False
            elif not agent[n] or first_speed[n] <= 0.05:
                at_fault = True
            elif _angle(st, ox[n][t], oy[n][t]) > math.radians(150):
                at_fault = False
            elif _seg_box(ego[t][0][0], ego[t][0][3], box):
                at_fault = True
            else:
                at_fault = ml[t] or nda[t]
            if at_fault:
                nc = min(nc, 0.0 if agent[n] else 0.5)
            else:
                ignore.add(n)

    dac = 0.0 if any(nda) else 1.0

    disp = [0.0]
    for t in range(1, steps):
        d = math.hypot(ego[t][1][0] - ego[t - 1][1][0], ego[t][1][1] - ego[t - 1][1][1])
        disp.append(d if onc[t] and not c_inter[t] else 0.0)
    worst = max(sum(disp[max(0, t - 10) : t + 1]) for t in range(steps))
    ddc = 1.0 if worst < 2.0 else 0.5 if worst < 6.0 else 0.0

    tlc = 1.0
    for ring, active in zip(obs.red_light_rings, obs.red_light_active):
        ring = ring.tolist()
        for t in range(steps):
            if active[t] and _box_ring(ego[t][0], ring):
                tlc = 0.0

    ttc, ignore = 1.0, set()
    for t in range(32):
        st = states[t]
        speed = math.hypot(st[S.VELOCITY_X], st[S.VELOCITY_Y])
        for k in (0, 3, 6, 9):
            shift = (speed * math.cos(st[S.HEADING]) * k * 0.1, speed * math.sin(st[S.HEADING]) * k * 0.1)
            proj = [(x + shift[0], y + shift[1]) for x, y in ego[t][0]]
            for n in range(n_obj):
                if ttc == 0.0 or n in ignore or not valid[n][t + k] or speed < 5e-3:
                    continue
                box = _corners(ox[n][t + k], oy[n][t + k], oh[n][t + k], length[n], width[n])
                if not _sat(proj, box):
                    continue
                angle = _angle(st, ox[n][t + k], oy[n][t + k])
                if angle < math.radians(30) or ((ml[t] or nda[t] or r_inter[t]) and angle <= math.radians(150)):
                    ttc = 0.0
                else:
                    ignore.add(n)

    lk, run = 1.0, 0
    for t in range(steps):
        if c_inter[t]:
            continue
        run = run + 1 if _dist_polyline(*ego[t][1], centerline) > 0.5 else 0
        if run >= 20:
            lk = 0.0
            break
    return {"nc": nc, "dac": dac, "ddc": ddc, "tlc": tlc, "ttc": ttc, "lk": lk}
