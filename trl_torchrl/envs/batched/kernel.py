"""`dynamics.frame` compiled (numba): every frame of one decision, scene by scene and vehicle by vehicle.

The torch frame spends its time in hundreds of small tensor ops per frame, each paying dispatch and a pass over
[B, N, N] or [B, N, 20] memory; here one scene's 20 frames run in a compiled loop that keeps its vehicles in cache,
and scenes run in parallel (`prange`). The maths, and the order of every step inside a frame, are `dynamics.frame`'s
(each function below names its torch twin), with three shortcuts that give the same values to rounding: the
steering-to-slip-angle chain in closed form (`_slip`), arcs' longitudinal coordinates computed only when asked for
(`_lon`), and the closest-lane search bounded by last frame's lane. `tests/test_batched.py` checks the two kernels
against each other in float64, frame by frame; the torch path stays the reference and the GPU path. Arithmetic is
float64 whatever the state's dtype (values are cast back on store).

Every helper is inlined (`inline="always"`): a call that passes arrays updates their reference counts atomically,
and in these few-flop helpers that costs more than the work itself; inlined, the states are the same bit for bit.
The price is compile time on first use per state dtype, then the kernel is loaded from numba's cache. What the
inlining changed, and the kernel's speed, are measured in results/README.md (Speed; results/speed/).
"""

from __future__ import annotations

import math
import sys
import threading

import numba as nb
import numpy as np
import torch

from trl_torchrl.envs.batched import dynamics as dyn
from trl_torchrl.envs.batched import geometry as geo

# numba freezes module globals at compile time: these are the constants of `dynamics` and `geometry`
LENGTH, WIDTH, DIAGONAL = dyn.LENGTH, dyn.WIDTH, dyn.DIAGONAL
TAU_PURSUIT, KP_A, KP_HEADING, KP_LATERAL, MAX_STEERING = (dyn.TAU_PURSUIT, dyn.KP_A, dyn.KP_HEADING,
                                                           dyn.KP_LATERAL, dyn.MAX_STEERING)
ACC_MAX, COMFORT_ACC_MAX, COMFORT_ACC_MIN = dyn.ACC_MAX, dyn.COMFORT_ACC_MAX, dyn.COMFORT_ACC_MIN
DISTANCE_WANTED, TIME_WANTED = dyn.DISTANCE_WANTED, dyn.TIME_WANTED
LANE_WIDTH, SPEED_LIMIT, VEHICLE_LENGTH, N_LANES = geo.LANE_WIDTH, geo.SPEED_LIMIT, geo.VEHICLE_LENGTH, geo.N_LANES
PREDICTION_TIMES = dyn.PREDICTION_TIMES.numpy().copy()
N_TIMES = PREDICTION_TIMES.shape[0]
TAN_MAX_STEERING = math.tan(MAX_STEERING)
CORNERS_X, CORNERS_Y = dyn._CORNERS_X.numpy().copy(), dyn._CORNERS_Y.numpy().copy()

# columns of the lane table
CIRCULAR, SX, SY, UX, UY, LEN, HEAD, CX, CY, RADIUS, PHASE, SENSE = range(12)


def lane_table(lanes: geo.Lanes, search: geo.SearchLanes) -> tuple[np.ndarray, ...]:
    """The lane table as float64 [20, 12] (columns above), priorities [20], the closest-lane visiting order
    (`Coords.ids`: straight lanes, then arcs, as `geometry.closest_lane` breaks ties), each lane's rank in it, and
    the front-vehicle search lanes (`search`) as ids [20, E] (-1 past a lane's last) and float64 offsets."""
    c = lanes.to(device="cpu", dtype=None)
    cols = [c.circular, c.start[:, 0], c.start[:, 1], c.direction[:, 0], c.direction[:, 1], c.length, c.heading,
            c.center[:, 0], c.center[:, 1], c.radius, c.start_phase, c.sense]
    table = np.stack([t.double().numpy() for t in cols], 1)  # a float32 table's values: that dtype's road
    visit = np.concatenate([np.flatnonzero(~c.circular.numpy()), np.flatnonzero(c.circular.numpy())])
    valid = search.valid.cpu().numpy()
    ids = np.where(valid, search.ids.cpu().numpy(), -1).astype(np.int64)
    return (np.ascontiguousarray(table), c.priority.numpy().astype(np.int64), visit.astype(np.int64),
            np.argsort(visit).astype(np.int64), np.ascontiguousarray(ids),
            np.ascontiguousarray(search.offset.cpu().double().numpy()))


@nb.njit(cache=True, error_model="numpy", inline="always")
def _wrap(a):
    """`geometry.wrap_to_pi` (Python-style modulo); the modulo of a value already in [0, 2 pi) is the value
    itself, so the common case skips it with the same result."""
    t = a + math.pi
    if 0.0 <= t < 2 * math.pi:
        return t - math.pi
    return t % (2 * math.pi) - math.pi


@nb.njit(cache=True, error_model="numpy", inline="always")
def _not_zero(a, eps=1e-2):
    if abs(a) > eps:
        return a
    return eps if a >= 0 else -eps


@nb.njit(cache=True, error_model="numpy", inline="always")
def _clip(a, lo, hi):
    return min(max(a, lo), hi)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _heading_at(L, k, s):
    """`geometry.heading_at` / `heading_at_ids`."""
    if L[k, CIRCULAR] > 0.5:
        return L[k, SENSE] * s / L[k, RADIUS] + L[k, PHASE] + 0.5 * math.pi * L[k, SENSE]
    return L[k, HEAD]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _position(L, k, s):
    """`geometry.position` on the lane's center line."""
    if L[k, CIRCULAR] > 0.5:
        phi = L[k, SENSE] * s / L[k, RADIUS] + L[k, PHASE]
        return L[k, CX] + L[k, RADIUS] * math.cos(phi), L[k, CY] + L[k, RADIUS] * math.sin(phi)
    return L[k, SX] + s * L[k, UX], L[k, SY] + s * L[k, UY]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _all_lanes(L, x, y, C):
    """`geometry.all_lanes` into C [m, 20, (s, r, lane heading)]: everything for straight lanes, the lateral
    coordinate for arcs; an arc's longitudinal coordinate and heading cost an atan2 and are computed when first
    asked for (`_lon`): most vehicles are far from most arcs."""
    for i in range(x.shape[0]):
        for k in range(N_LANES):
            if L[k, CIRCULAR] > 0.5:
                cx, cy = x[i] - L[k, CX], y[i] - L[k, CY]
                C[i, k, 0] = math.nan
                C[i, k, 1] = L[k, SENSE] * (L[k, RADIUS] - math.sqrt(cx * cx + cy * cy))
            else:
                dx, dy = x[i] - L[k, SX], y[i] - L[k, SY]
                C[i, k, 0] = dx * L[k, UX] + dy * L[k, UY]
                C[i, k, 1] = dy * L[k, UX] - dx * L[k, UY]
                C[i, k, 2] = L[k, HEAD]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _lon(L, C, x, y, i, k):
    """Vehicle i's longitudinal coordinate in lane k (C[i, k, 2], the lane heading there, is set with it)."""
    if math.isnan(C[i, k, 0]):
        cx, cy, phase = x[i] - L[k, CX], y[i] - L[k, CY], L[k, PHASE]
        phi = phase + _wrap(math.atan2(cy, cx) - phase)
        C[i, k, 0] = L[k, SENSE] * (phi - phase) * L[k, RADIUS]
        C[i, k, 2] = phi + 0.5 * math.pi * L[k, SENSE]
    return C[i, k, 0]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _closest_lane(L, visit, rank, C, x, y, i, heading, guess):
    """`geometry.closest_lane`: the lane of least |lat| + distance past the ends + |heading error|, ties to the
    first in visiting order. The distance to `guess` (last frame's lane, nearly always still the closest) bounds
    the search, and each lane's sum, built term by term as torch does, is dropped once a partial sum exceeds the
    bound (rounding is monotone: the whole sum would too), mostly before its longitudinal coordinate is needed."""
    s = _lon(L, C, x, y, i, guess)
    best = abs(C[i, guess, 1]) + max(s - L[guess, LEN], 0.0) + max(-s, 0.0) + abs(_wrap(heading - C[i, guess, 2]))
    best_id = guess
    for c in range(N_LANES):
        k = visit[c]
        d = abs(C[i, k, 1])
        if d > best or k == guess:
            continue
        s = _lon(L, C, x, y, i, k)
        d = d + max(s - L[k, LEN], 0.0) + max(-s, 0.0)
        if d > best:
            continue
        d = d + abs(_wrap(heading - C[i, k, 2]))
        if d < best or (d == best and c < rank[best_id]):
            best, best_id = d, k
    return best_id


@nb.njit(cache=True, error_model="numpy", inline="always")
def _slip(L, k, s, r, heading, speed):
    """`dynamics.steering_control` in target lane k at (s, r), then the bicycle model's slip angle
    beta = atan(tan(steering) / 2), as (cos beta, sin beta) in closed form. The controller asks for a slip
    angle with sine u and steers atan2(2u, sqrt(1 - u^2)), whose half tangent is u / sqrt(1 - u^2): beta is that
    slip angle itself, unless the steering saturates at +-pi/3 (tan = +-sqrt(3)). Six inverse and direct
    trigonometric calls per vehicle and frame fewer than the torch path, the same value to rounding."""
    future_heading = _heading_at(L, k, s + speed * TAU_PURSUIT)
    heading_ref = future_heading
    if r != 0.0:  # on the center line (most vehicles on straight lanes) the correction is asin(0) = 0
        heading_cmd = math.asin(_clip(-KP_LATERAL * r / _not_zero(speed), -1.0, 1.0))
        heading_ref = future_heading + _clip(heading_cmd, -math.pi / 4, math.pi / 4)
    heading_rate = KP_HEADING * _wrap(heading_ref - heading)
    u = _clip(LENGTH / 2 / _not_zero(speed) * heading_rate, -1.0, 1.0)
    c = math.sqrt(1.0 - u * u)
    if 2.0 * abs(u) <= TAN_MAX_STEERING * c:
        return c, u
    half_tan = math.copysign(TAN_MAX_STEERING / 2, u)
    cos_beta = 1.0 / math.sqrt(1.0 + half_tan * half_tan)
    return cos_beta, half_tan * cos_beta


@nb.njit(cache=True, error_model="numpy", inline="always")
def _front_vehicle(L, SI, SO, C, x, y, i, k):
    """`dynamics._front_vehicle`: the nearest other vehicle on a search lane of lane k (row k of `SI`, offsets
    `SO`; 1 m margin; each vehicle on its first search lane) at or ahead of i's projection on k; -1 if none."""
    s_i = _lon(L, C, x, y, i, k)
    best, front = math.inf, -1
    for j in range(x.shape[0]):
        if j == i:
            continue
        for e in range(SI.shape[1]):
            q = SI[k, e]
            if q < 0:
                break
            if abs(C[j, q, 1]) > LANE_WIDTH / 2 + 1.0:
                continue
            s_j = _lon(L, C, x, y, j, q)
            if s_j >= -VEHICLE_LENGTH and s_j < L[q, LEN] + VEHICLE_LENGTH:
                s_j += SO[k, e]
                if s_j >= s_i and s_j < best:
                    best, front = s_j, j
                break
    return front


@nb.njit(cache=True, error_model="numpy", inline="always")
def _idm(L, C, x, y, cos_h, sin_h, speed, target_speed, delta, own, i, front):
    """`dynamics._idm`: IDM acceleration of i behind `front` (-1: free road), the gap along i's own lane."""
    v = speed[i]
    target = _clip(target_speed[i], 0.0, SPEED_LIMIT)
    acc = COMFORT_ACC_MAX * (1 - math.pow(max(v, 0.0) / abs(_not_zero(target)), delta[i]))
    if front < 0:
        return acc
    dv = v - speed[front] * (cos_h[front] * cos_h[i] + sin_h[front] * sin_h[i])
    d_star = DISTANCE_WANTED + v * TIME_WANTED + v * dv / (2 * math.sqrt(-COMFORT_ACC_MAX * COMFORT_ACC_MIN))
    gap = _lon(L, C, x, y, front, own) - _lon(L, C, x, y, i, own)
    return acc - COMFORT_ACC_MAX * (d_star / _not_zero(gap)) ** 2


@nb.njit(cache=True, error_model="numpy", inline="always")
def _corners_inside(c1x, c1y, h1, l1, w1, c2x, c2y, h2, l2, w2):
    """`dynamics.corners_inside`."""
    c1, s1, c2, s2 = math.cos(h1), math.sin(h1), math.cos(h2), math.sin(h2)
    for k in range(CORNERS_X.shape[0]):
        px, py = CORNERS_X[k] * (l1 / 2), CORNERS_Y[k] * (w1 / 2)
        dx, dy = c1x + c1 * px - s1 * py - c2x, c1y + s1 * px + c1 * py - c2y
        if abs(c2 * dx - s2 * dy) <= l2 / 2 and abs(s2 * dx + c2 * dy) <= w2 / 2:
            return True
    return False


@nb.njit(cache=True, error_model="numpy", inline="always")
def _regulate(L, prio, C, x, y, cos_h, sin_h, speed, lane, route, stage, target_speed, yielding, order, ego, P, box):
    """`dynamics.regulate`: release last round's yielders, predict 3 s along the routes, make the lower-priority
    vehicle of every conflicting pair yield (never the ego)."""
    m = x.shape[0]
    for i in range(m):
        if yielding[i]:
            target_speed[i] = SPEED_LIMIT
        yielding[i] = False
    for i in range(m):  # `predict_along_route`: P[i, t] = x, y, heading; box[i] = x and y extent of the path
        s0 = _lon(L, C, x, y, i, lane[i])
        lo_x = lo_y = math.inf
        hi_x = hi_y = -math.inf
        for t in range(N_TIMES):
            lon, stg = s0 + speed[i] * PREDICTION_TIMES[t], stage[i]
            for _ in range(2):
                lane_len = L[route[i, stg], LEN]
                if stg < 2 and lon > lane_len:
                    lon, stg = lon - lane_len, stg + 1
            k = route[i, stg]
            px, py = _position(L, k, lon)
            P[i, t, 0], P[i, t, 1], P[i, t, 2] = px, py, _heading_at(L, k, lon)
            lo_x, hi_x, lo_y, hi_y = min(lo_x, px), max(hi_x, px), min(lo_y, py), max(hi_y, py)
        box[i, 0], box[i, 1], box[i, 2], box[i, 3] = lo_x, hi_x, lo_y, hi_y
    bl, bw = 1.5 * LENGTH, 0.9 * WIDTH
    for i in range(m):
        for j in range(i + 1, m):
            if (max(box[i, 0] - box[j, 1], box[j, 0] - box[i, 1]) > LENGTH
                    or max(box[i, 2] - box[j, 3], box[j, 2] - box[i, 3]) > LENGTH):
                continue
            conflict = False
            for t in range(N_TIMES):
                xi, yi, hi = P[i, t, 0], P[i, t, 1], P[i, t, 2]
                xj, yj, hj = P[j, t, 0], P[j, t, 1], P[j, t, 2]
                if (xi - xj) ** 2 + (yi - yj) ** 2 <= LENGTH**2 and (
                        _corners_inside(xi, yi, hi, bl, bw, xj, yj, hj, bl, bw)
                        or _corners_inside(xj, yj, hj, bl, bw, xi, yi, hi, bl, bw)):
                    conflict = True
                    break
            if not conflict:
                continue
            pi, pj = prio[lane[i]], prio[lane[j]]
            dx, dy = x[j] - x[i], y[j] - y[i]
            fd_i = cos_h[i] * dx + sin_h[i] * dy
            fd_j = cos_h[j] * -dx + sin_h[j] * -dy
            if pi == pj:  # the first of the pair in highway-env's list yields if it is behind, else the other
                i_yields = fd_i > fd_j if order[i] < order[j] else not fd_j > fd_i
            else:
                i_yields = pi < pj
            yielding[i if i_yields else j] = True
    if ego >= 0:
        yielding[ego] = False
    for i in range(m):
        if yielding[i]:
            target_speed[i] = 0.0


@nb.njit(cache=True, error_model="numpy", inline="always")
def _interval_distance(lo_a, hi_a, lo_b, hi_b):
    return lo_b - hi_a if lo_a < lo_b else lo_a - hi_b


@nb.njit(cache=True, error_model="numpy", inline="always")
def _sat(ax, ay, ca, sa, avx, avy, bx, by, cb, sb, bvx, bvy, dt):
    """`dynamics.sat_collision` for one pair (headings as cos, sin): (intersecting, will intersect within dt,
    separating translation)."""
    normals_x = (-ca, -sa, ca, sa, -cb, -sb, cb, sb)
    normals_y = (-sa, ca, sa, -ca, -sb, cb, sb, -cb)
    intersecting, will = True, True
    best, tx, ty = math.inf, 0.0, 0.0
    for k in range(8):
        nx, ny = normals_x[k], normals_y[k]
        pa, pb = ax * nx + ay * ny, bx * nx + by * ny
        ea = LENGTH / 2 * abs(ca * nx + sa * ny) + WIDTH / 2 * abs(-sa * nx + ca * ny)
        eb = LENGTH / 2 * abs(cb * nx + sb * ny) + WIDTH / 2 * abs(-sb * nx + cb * ny)
        min_a, max_a, min_b, max_b = pa - ea, pa + ea, pb - eb, pb + eb
        if _interval_distance(min_a, max_a, min_b, max_b) > 0:
            intersecting = False
        vp = ((avx - bvx) * nx + (avy - bvy) * ny) * dt
        if vp < 0:
            min_a += vp
        else:
            max_a += vp
        dist = _interval_distance(min_a, max_a, min_b, max_b)
        if dist > 0:
            will = False
        if abs(dist) < best:
            best, tx, ty = abs(dist), nx, ny
    sign = 1.0 if (ax - bx) * tx + (ay - by) * ty > 0 else -1.0
    return intersecting, will, best * sign * tx, best * sign * ty


@nb.njit(cache=True, error_model="numpy", inline="always")
def _collide(x, y, cos_h, sin_h, speed, crashed, impact_x, impact_y, has_impact, order, dt, last):
    """`dynamics.collide`: crash intersecting pairs; push apart those that will intersect within dt (a vehicle in
    several such pairs keeps the push of the last pair in highway-env's loop order)."""
    m = x.shape[0]
    last[:] = -1
    for i in range(m):
        for j in range(i + 1, m):
            a, b = (i, j) if order[i] < order[j] else (j, i)  # highway-env's loop order: a is first in its list
            reach = DIAGONAL + speed[a] * dt
            if (x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2 > reach**2:
                continue
            va, vb = speed[a], speed[b]
            inter, will, tx, ty = _sat(x[a], y[a], cos_h[a], sin_h[a], va * cos_h[a], va * sin_h[a],
                                       x[b], y[b], cos_h[b], sin_h[b], vb * cos_h[b], vb * sin_h[b], dt)
            if inter:
                crashed[a] = crashed[b] = True
            if will:
                key = order[a] * 65536 + order[b]
                if key > last[a]:
                    last[a], impact_x[a], impact_y[a] = key, tx / 2, ty / 2
                if key > last[b]:
                    last[b], impact_x[b], impact_y[b] = key, -tx / 2, -ty / 2
    for i in range(m):
        if last[i] >= 0:
            has_impact[i] = True


@nb.njit(cache=True, error_model="numpy", parallel=True)
def run_frames(L, prio, visit, rank, SI, SO, x, y, heading, speed, alive, crashed, lane, route, stage, target_speed,
               yielding, delta, impact_x, impact_y, has_impact, ego_accel, odometer, road_steps, order,
               frames, dt, meta, ego_present, v_lo, v_hi):
    """`frames` x `dynamics.frame` on every scene of the state arrays ([B, N] / [B]), in place. Each scene's
    vehicles are gathered into dense float64 arrays (in slot order, so ties break as in torch), stepped, and
    scattered back; free slots are left as they are (nothing reads them before a spawn rewrites them)."""
    B = x.shape[0]
    period = int(1 / dt / 2)  # RegulatedRoad.REGULATION_FREQUENCY = 2
    for b in nb.prange(B):
        ids = np.flatnonzero(alive[b])
        m = ids.shape[0]
        ego = 0 if alive[b, 0] else -1  # slot 0 is the ego's (empty while a new scene warms up)
        X, Y, Hd, V = x[b, ids].astype(np.float64), y[b, ids].astype(np.float64), \
            heading[b, ids].astype(np.float64), speed[b, ids].astype(np.float64)
        TS, D = target_speed[b, ids].astype(np.float64), delta[b, ids].astype(np.float64)
        IX, IY = impact_x[b, ids].astype(np.float64), impact_y[b, ids].astype(np.float64)
        Cr, Ln, Rt, Sg = crashed[b, ids], lane[b, ids], route[b][ids], stage[b, ids]
        Yd, HI, Od = yielding[b, ids], has_impact[b, ids], order[b, ids]
        C, P, box = np.empty((m, N_LANES, 3)), np.empty((m, N_TIMES, 3)), np.empty((m, 4))
        cos_h, sin_h, acc, last = np.cos(Hd), np.sin(Hd), np.zeros(m), np.empty(m, np.int64)
        cos_beta, sin_beta = np.ones(m), np.zeros(m)
        odo = float(odometer[b])
        _all_lanes(L, X, Y, C)
        for _ in range(frames):
            # act: follow the route (next lane 2.5 m before the end), steering, IDM
            for i in range(m):
                k = Rt[i, Sg[i]]
                if (not Cr[i] or i == ego) and Sg[i] < 2 and _lon(L, C, X, Y, i, k) > L[k, LEN] - VEHICLE_LENGTH / 2:
                    Sg[i] += 1
                    k = Rt[i, Sg[i]]
                cos_beta[i], sin_beta[i] = _slip(L, k, _lon(L, C, X, Y, i, k), C[i, k, 1], Hd[i], V[i])
                own = Ln[i]
                a = _idm(L, C, X, Y, cos_h, sin_h, V, TS, D, own, i, _front_vehicle(L, SI, SO, C, X, Y, i, own))
                if k != own:  # the last 2.5 m of a lane: also mind the target lane's front vehicle
                    a = min(a, _idm(L, C, X, Y, cos_h, sin_h, V, TS, D, own, i,
                                    _front_vehicle(L, SI, SO, C, X, Y, i, k)))
                acc[i] = _clip(a, -ACC_MAX, ACC_MAX)
            if ego_present and ego >= 0:
                if meta:
                    acc[ego] = KP_A * (TS[ego] - V[ego])
                else:
                    acc[ego] = max(min(ego_accel[b], (v_hi - V[ego]) / dt), (v_lo - V[ego]) / dt)
            # step: the regulation, then the kinematic bicycle, the closest lane, collisions
            road_steps[b] += 1
            if road_steps[b] % period == 0:
                _regulate(L, prio, C, X, Y, cos_h, sin_h, V, Ln, Rt, Sg, TS, Yd, Od, ego, P, box)
            if ego_present and ego >= 0:
                odo += abs(V[ego]) * dt
            for i in range(m):  # crashed vehicles brake to a stop with straight wheels (beta = 0)
                cb, sb, a = (1.0, 0.0, -V[i]) if Cr[i] else (cos_beta[i], sin_beta[i], acc[i])
                X[i] = X[i] + V[i] * (cos_h[i] * cb - sin_h[i] * sb) * dt + (IX[i] if HI[i] else 0.0)
                Y[i] = Y[i] + V[i] * (sin_h[i] * cb + cos_h[i] * sb) * dt + (IY[i] if HI[i] else 0.0)
                Cr[i] = Cr[i] or HI[i]
                HI[i], IX[i], IY[i] = False, 0.0, 0.0
                h = Hd[i] + V[i] * sb / (LENGTH / 2) * dt
                V[i] = V[i] + a * dt
                if h != Hd[i]:  # straight wheels or standstill: the heading, and so its cos and sin, stay
                    Hd[i], cos_h[i], sin_h[i] = h, math.cos(h), math.sin(h)
            _all_lanes(L, X, Y, C)
            for i in range(m):
                Ln[i] = _closest_lane(L, visit, rank, C, X, Y, i, Hd[i], Ln[i])
            _collide(X, Y, cos_h, sin_h, V, Cr, IX, IY, HI, Od, dt, last)
        x[b, ids], y[b, ids], heading[b, ids], speed[b, ids] = X, Y, Hd, V
        target_speed[b, ids], impact_x[b, ids], impact_y[b, ids] = TS, IX, IY
        crashed[b, ids], lane[b, ids], stage[b, ids], yielding[b, ids], has_impact[b, ids] = Cr, Ln, Sg, Yd, HI
        odometer[b] = odo


_FIELDS = ("x", "y", "heading", "speed", "alive", "crashed", "lane", "route", "stage", "target_speed", "yielding",
           "delta", "impact_x", "impact_y", "has_impact", "ego_accel", "odometer", "road_steps", "order")


def frames(tables: tuple, st: dyn.State, n_frames: int, dt: float, ego_mode: str, ego_present: bool,
           speed_range: tuple[float, float]) -> None:
    """`n_frames` x `dynamics.frame(..., ego_mode, ego_present, speed_range)` on a CPU state, in place. `tables`:
    `lane_table(lanes, search)`. Runs on `torch.get_num_threads()` threads (one knob for both paths)."""
    arrays = []
    for name in _FIELDS:
        t = getattr(st, name)
        if t.device.type != "cpu" or not t.is_contiguous():
            raise ValueError(f"the numba kernel steps contiguous CPU states ({name} is not): use kernel='torch'")
        arrays.append(t.numpy())  # views: the kernel writes the state's tensors
    threads = torch.get_num_threads()
    nb.set_num_threads(max(1, min(threads, nb.config.NUMBA_NUM_THREADS)))
    # no signatures yet: this process compiles (or loads from the cache); NUMBA_DISABLE_JIT=1: a plain function
    note = _compile_note() if not getattr(run_frames, "signatures", True) else None
    try:
        run_frames(*tables, *arrays, int(n_frames), float(dt), ego_mode == "meta", bool(ego_present),
                   float(speed_range[0]), float(speed_range[1]))
    finally:
        if note is not None:
            note.cancel()
    if torch.get_num_threads() != threads:  # numba's OpenMP layer resizes the OpenMP pool it shares with torch
        torch.set_num_threads(threads)


COMPILE_NOTE_AFTER_S = 3.0


def _compile_note() -> threading.Timer:
    """A line on stderr if a process's first call outlasts COMPILE_NOTE_AFTER_S: loaded from numba's cache it takes
    a fraction of a second, so a long wait is the compile of a cold cache, which would otherwise look like a hang."""
    note = threading.Timer(COMPILE_NOTE_AFTER_S, print, ("compiling the batched simulator's numba kernel: the first "
                                                         "use on this machine takes about a minute, then it is "
                                                         "cached",), {"file": sys.stderr, "flush": True})
    note.daemon = True
    note.start()
    return note
