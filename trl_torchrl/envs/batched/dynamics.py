"""The intersection's traffic as tensors: B scenes x N vehicle slots (slot 0 is the ego), stepped frame by frame.

Each function mirrors one piece of highway-env 1.12 and says which; the order inside a frame is highway-env's:
`road.act()` (every vehicle picks steering and acceleration from the current state), then `road.step(dt)`
(the regulation every `freq / 2` frames, the kinematic bicycle update with the closest-lane lookup, the pairwise
collision test). Everything is vectorised over scenes and vehicles; expensive pairwise tests (rectangles for the
regulation's conflict prediction, SAT for collisions) run only on the pairs that pass highway-env's own
distance pre-checks, gathered with `nonzero`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch

from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.geometry import Lanes

LENGTH, WIDTH = 5.0, 2.0  # Vehicle.LENGTH / WIDTH
DIAGONAL = math.hypot(LENGTH, WIDTH)
# ControlledVehicle's low-level controllers (eqs. 14-18).
TAU_PURSUIT = 0.1  # 0.5 * TAU_HEADING
KP_A, KP_HEADING, KP_LATERAL = 1 / 0.6, 1 / 0.2, 1 / 0.6
MAX_STEERING = math.pi / 3
# IDM with the paper's Table I (set on the IDMVehicle class by `_make_vehicles`).
ACC_MAX, COMFORT_ACC_MAX, COMFORT_ACC_MIN, DISTANCE_WANTED, TIME_WANTED = 6.0, 6.0, -3.0, 7.0, 1.5
DELTA_RANGE = (3.5, 4.5)
# RegulatedRoad: conflicts predicted over 3 s at constant speed along the route, at 0.25 s steps.
PREDICTION_TIMES = torch.arange(0.25, 3.0, 0.25, dtype=torch.float64)


@dataclass
class State:
    """All per-scene and per-vehicle tensors ([B] or [B, N]); `alive` masks the free slots."""

    x: torch.Tensor
    y: torch.Tensor
    heading: torch.Tensor
    speed: torch.Tensor
    alive: torch.Tensor  # bool
    crashed: torch.Tensor  # bool
    lane: torch.Tensor  # closest lane id (`vehicle.lane_index`)
    route: torch.Tensor  # [B, N, 3] lane ids: incoming, turn, exit
    stage: torch.Tensor  # index into route of the target lane (`target_lane_index`)
    target_speed: torch.Tensor  # IDM / meta-ego target; the regulation sets 0 to make a vehicle yield
    yielding: torch.Tensor  # bool
    delta: torch.Tensor  # IDM velocity exponent, randomised per vehicle
    impact_x: torch.Tensor  # pending collision push (applied at the next kinematic step, which marks a crash)
    impact_y: torch.Tensor
    has_impact: torch.Tensor  # bool
    ego_accel: torch.Tensor  # [B] commanded acceleration of the accel ego
    odometer: torch.Tensor  # [B] distance driven by the ego
    road_steps: torch.Tensor  # [B] frames since the road was built (regulation phase)
    time: torch.Tensor  # [B] decisions since reset
    key: torch.Tensor  # [B] int64 scene key of the current episode (counter-based random draws)
    order: torch.Tensor  # [B, N] int64 position in highway-env's vehicle list (ties go by it, as there)

    @classmethod
    def empty(cls, batch: int, n: int, device, dtype) -> State:
        f = {"device": device, "dtype": dtype}
        b = {"device": device, "dtype": torch.bool}
        i = {"device": device, "dtype": torch.int64}
        z = torch.zeros
        return cls(x=z(batch, n, **f), y=z(batch, n, **f), heading=z(batch, n, **f), speed=z(batch, n, **f),
                   alive=z(batch, n, **b), crashed=z(batch, n, **b), lane=z(batch, n, **i),
                   route=z(batch, n, 3, **i), stage=z(batch, n, **i), target_speed=z(batch, n, **f),
                   yielding=z(batch, n, **b), delta=torch.full((batch, n), 4.0, **f), impact_x=z(batch, n, **f),
                   impact_y=z(batch, n, **f), has_impact=z(batch, n, **b), ego_accel=z(batch, **f),
                   odometer=z(batch, **f), road_steps=z(batch, **i), time=z(batch, **i), key=z(batch, **i),
                   order=z(batch, n, **i))

    @classmethod
    def cat(cls, states: list[State]) -> State:
        """Scenes of several states side by side (e.g. highway-env scenes copied in one by one)."""
        return cls(**{f.name: torch.cat([getattr(s, f.name) for s in states]) for f in fields(cls)})

    def index(self, idx) -> State:
        return State(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    def assign(self, idx, other: State) -> None:
        for f in fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)

    def slots(self, n: int) -> State:
        """A view of the first `n` vehicle slots (per-scene fields as they are)."""
        return State(**{f.name: (t[:, :n] if t.dim() >= 2 else t)
                        for f in fields(self) for t in [getattr(self, f.name)]})

    def put_slots(self, sub: State) -> None:
        """Write back a `slots(n)` state whose fields were replaced."""
        for f in fields(self):
            t, u = getattr(self, f.name), getattr(sub, f.name)
            if t.dim() >= 2:
                t[:, :u.shape[1]] = u
            else:
                setattr(self, f.name, u)

    def clone(self) -> State:
        return State(**{f.name: getattr(self, f.name).clone() for f in fields(self)})


# -- counter-based random numbers: a scene's draws depend only on its key, never on the other scenes ----------------
_M32 = 0xFFFFFFFF


def mix32(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer hash (lowbias32) in int64 arithmetic; products wrap, the mask keeps the low 32 bits."""
    x = x & _M32
    x = x ^ (x >> 16)
    x = (x * 0x7FEB352D) & _M32
    x = x ^ (x >> 15)
    x = (x * 0x846CA68B) & _M32
    return x ^ (x >> 16)


def uniform(key: torch.Tensor, counter: int | torch.Tensor, dtype) -> torch.Tensor:
    """U(0, 1) draw number `counter` (an int or a tensor, broadcast against `key`) of each scene key (int64)."""
    counter = counter if isinstance(counter, torch.Tensor) else torch.full_like(key, counter)
    h = mix32(mix32(key ^ mix32(counter)) + 0x9E3779B9)
    return (h.to(torch.float64) + 0.5).div(2.0**32).to(dtype)


def normal(key: torch.Tensor, counter: int | torch.Tensor, dtype) -> torch.Tensor:
    u1, u2 = uniform(key, 2 * counter + 1_000_001, torch.float64), uniform(key, 2 * counter + 1_000_002, torch.float64)
    return (torch.sqrt(-2 * torch.log(u1)) * torch.cos(2 * math.pi * u2)).to(dtype)


def not_zero(x: torch.Tensor, eps: float = 1e-2) -> torch.Tensor:
    return torch.where(x.abs() > eps, x, torch.where(x >= 0, torch.full_like(x, eps), torch.full_like(x, -eps)))


# -- controllers ----------------------------------------------------------------------------------------------------
def steering_control(lanes: Lanes, lane_ids: torch.Tensor, s: torch.Tensor, r: torch.Tensor, heading,
                     speed) -> torch.Tensor:
    """`ControlledVehicle.steering_control` given the (s, r) coordinates in the target lane `lane_ids`: lateral
    P-control -> heading reference -> heading P-control -> steering through the bicycle model (eqs. 14-18)."""
    future_heading = geo.heading_at_ids(lanes, lane_ids, s + speed * TAU_PURSUIT)
    heading_cmd = torch.asin((-KP_LATERAL * r / not_zero(speed)).clamp(-1, 1))
    heading_ref = future_heading + heading_cmd.clamp(-math.pi / 4, math.pi / 4)
    heading_rate = KP_HEADING * geo.wrap_to_pi(heading_ref - heading)
    slip = torch.asin((LENGTH / 2 / not_zero(speed) * heading_rate).clamp(-1, 1))
    # atan(2 tan(slip)) written with atan2: in float32, asin(1) rounds above pi/2 and tan() flips sign there, which
    # would steer a saturated (near-standstill) vehicle the wrong way
    return torch.atan2(2 * torch.sin(slip), torch.cos(slip)).clamp(-MAX_STEERING, MAX_STEERING)


def _front_vehicle(lanes: Lanes, st: State, coords: geo.Coords, lane_ids: torch.Tensor, rows: tuple | None = None,
                   pair: tuple | None = None, search: geo.SearchLanes | None = None):
    """`Road.neighbour_vehicles(v, lane)`'s front vehicle: the nearest other vehicle at or ahead of v's projection
    on `lane`, among those on a search lane of `lane` (`search`; None: the lane alone, as in intersection-v0)
    within a 1 m margin, their coordinate shifted into `lane`'s. `rows` (b, i) restricts the search to some
    vehicles (`lane_ids` then has one lane per row); `pair`: the coordinates of all vehicles in `lane_ids`, if
    known."""
    n = st.x.shape[1]
    if rows is None:
        s_i, _ = coords.at(lane_ids)
        other = st.alive.unsqueeze(1) & ~torch.eye(n, dtype=torch.bool, device=st.x.device)
    else:
        b, i = rows
        s_i = coords.s[b, i, coords.col[lane_ids]]
        other = st.alive[b] & (torch.arange(n, device=st.x.device) != i.unsqueeze(-1))
    s_v = matched = None
    for e in range(1 if search is None else search.ids.shape[1]):
        ids = lane_ids if e == 0 else search.ids[lane_ids, e]
        if e == 0 and pair is not None:
            s_j, r_j = pair
        else:
            s_j, r_j = coords.pairwise(ids) if rows is None else coords.column(ids, rows)  # [B, N, N] / [P, N]
        length = lanes.length[ids].unsqueeze(-1)
        on = ((r_j.abs() <= geo.LANE_WIDTH / 2 + 1.0) & (s_j >= -geo.VEHICLE_LENGTH)
              & (s_j < length + geo.VEHICLE_LENGTH))
        if e == 0:
            s_v, matched = s_j, on
            continue
        on = on & search.valid[lane_ids, e].unsqueeze(-1) & ~matched  # each vehicle on its first search lane
        s_v = torch.where(on, s_j + search.offset[lane_ids, e].unsqueeze(-1), s_v)
        matched = matched | on
    ahead = other & matched & (s_v >= s_i.unsqueeze(-1))
    _, j_front = torch.where(ahead, s_v, torch.full_like(s_v, math.inf)).min(-1)
    return j_front, ahead.any(-1)


def _idm(st: State, s_own: torch.Tensor, s_own_pair: torch.Tensor, j_front: torch.Tensor,
         has_front: torch.Tensor) -> torch.Tensor:
    """`IDMVehicle.acceleration` (eqs. 19-20, Table I) given each vehicle's front vehicle; the gap is measured along
    the vehicle's own (closest) lane, as `lane_distance_to` does."""
    target = st.target_speed.clamp(0, geo.SPEED_LIMIT)
    acc = COMFORT_ACC_MAX * (1 - torch.pow(st.speed.clamp(min=0) / not_zero(target).abs(), st.delta))
    s_f = s_own_pair.gather(-1, j_front.unsqueeze(-1)).squeeze(-1)
    v_front, h_front = st.speed.gather(1, j_front), st.heading.gather(1, j_front)
    # dv = (v_i - v_j) . direction_i, with velocity = speed * direction (no slip angle, as highway-env)
    dv = st.speed - v_front * (torch.cos(h_front) * torch.cos(st.heading) + torch.sin(h_front) * torch.sin(st.heading))
    d_star = (DISTANCE_WANTED + st.speed * TIME_WANTED
              + st.speed * dv / (2 * math.sqrt(-COMFORT_ACC_MAX * COMFORT_ACC_MIN)))
    gap_term = COMFORT_ACC_MAX * (d_star / not_zero(s_f - s_own)) ** 2
    return acc - torch.where(has_front, gap_term, torch.zeros_like(acc))


def idm_acceleration(lanes: Lanes, st: State, coords: geo.Coords, target_lane: torch.Tensor,
                     search: geo.SearchLanes | None = None) -> torch.Tensor:
    """IDMVehicle.act's longitudinal command: IDM behind the front vehicle of the closest lane and, while the
    target lane differs (the last 2.5 m of a lane), the min with IDM behind the target lane's front vehicle
    (front vehicles found on `search`'s lanes; the gap always along the closest lane)."""
    s_own, _ = coords.at(st.lane)
    s_own_pair, r_own_pair = coords.pairwise(st.lane)
    j_front, has_front = _front_vehicle(lanes, st, coords, st.lane, pair=(s_own_pair, r_own_pair), search=search)
    acc = _idm(st, s_own, s_own_pair, j_front, has_front)
    switching = st.alive & (target_lane != st.lane)
    if bool(switching.any()):
        rows = switching.nonzero(as_tuple=True)
        j_t, has_t = _front_vehicle(lanes, st, coords, target_lane[rows], rows, search=search)
        j2, has2 = j_front.clone(), torch.zeros_like(has_front)
        j2[rows], has2[rows] = j_t, has_t
        acc = torch.where(switching, torch.minimum(acc, _idm(st, s_own, s_own_pair, j2, has2)), acc)
    return acc.clamp(-ACC_MAX, ACC_MAX)


# -- pairwise geometry -------------------------------------------------------------------------------------------
# rect_corners(include_midpoints, include_center), in half-lengths / half-widths: corners, center, midpoints
_CORNERS_X = torch.tensor([-1.0, -1, 1, 1, 0, -1, 1, 0, 0], dtype=torch.float64)
_CORNERS_Y = torch.tensor([-1.0, 1, 1, -1, 0, 0, 0, -1, 1], dtype=torch.float64)

def corners_inside(c1x, c1y, h1, l1, w1, c2x, c2y, h2, l2, w2) -> torch.Tensor:
    """`utils.has_corner_inside(rect1, rect2)`: any of rect1's corners, edge midpoints or center inside rect2, with
    highway-env's `point_in_rotated_rectangle` (which rotates by +angle; kept as is)."""
    px = _CORNERS_X.to(device=c1x.device, dtype=c1x.dtype) * (l1 / 2)
    py = _CORNERS_Y.to(device=c1x.device, dtype=c1x.dtype) * (w1 / 2)
    c1, s1 = torch.cos(h1).unsqueeze(-1), torch.sin(h1).unsqueeze(-1)
    wx = c1x.unsqueeze(-1) + c1 * px - s1 * py
    wy = c1y.unsqueeze(-1) + s1 * px + c1 * py
    dx, dy = wx - c2x.unsqueeze(-1), wy - c2y.unsqueeze(-1)
    c2, s2 = torch.cos(h2).unsqueeze(-1), torch.sin(h2).unsqueeze(-1)
    ux, uy = c2 * dx - s2 * dy, s2 * dx + c2 * dy
    return ((ux.abs() <= l2 / 2) & (uy.abs() <= w2 / 2)).any(-1)


def sat_collision(ax, ay, ah, avx, avy, bx, by, bh, bvx, bvy, dt: float):
    """`utils.are_polygons_intersecting` for two LENGTH x WIDTH boxes (any batch shape): intersecting now, will
    intersect within dt at constant velocity, and the translation that separates them (for a, -it for b).

    The 8 edge normals are visited in highway-env's order (polygon a then b; -u, +lat, +u, -lat each) so the
    minimum-distance axis, and with it the push, is the same one."""
    ca, sa, cb, sb = torch.cos(ah), torch.sin(ah), torch.cos(bh), torch.sin(bh)
    nx = torch.stack([-ca, -sa, ca, sa, -cb, -sb, cb, sb], -1)
    ny = torch.stack([-sa, ca, sa, -ca, -sb, cb, sb, -cb], -1)

    def half_extent(c, s):  # of a box with heading (c, s) projected on every normal
        return LENGTH / 2 * (c.unsqueeze(-1) * nx + s.unsqueeze(-1) * ny).abs() + WIDTH / 2 * (
            -s.unsqueeze(-1) * nx + c.unsqueeze(-1) * ny).abs()

    pa = ax.unsqueeze(-1) * nx + ay.unsqueeze(-1) * ny
    pb = bx.unsqueeze(-1) * nx + by.unsqueeze(-1) * ny
    ea, eb = half_extent(ca, sa), half_extent(cb, sb)
    min_a, max_a, min_b, max_b = pa - ea, pa + ea, pb - eb, pb + eb

    def interval_distance(lo_a, hi_a, lo_b, hi_b):
        return torch.where(lo_a < lo_b, lo_b - hi_a, lo_a - hi_b)

    intersecting = (interval_distance(min_a, max_a, min_b, max_b) <= 0).all(-1)
    vp = ((avx - bvx).unsqueeze(-1) * nx + (avy - bvy).unsqueeze(-1) * ny) * dt
    min_a2, max_a2 = torch.where(vp < 0, min_a + vp, min_a), torch.where(vp < 0, max_a, max_a + vp)
    dist = interval_distance(min_a2, max_a2, min_b, max_b)
    will_intersect = (dist <= 0).all(-1)
    k = dist.abs().argmin(-1, keepdim=True)
    mag = dist.abs().gather(-1, k).squeeze(-1)
    kx, ky = nx.gather(-1, k).squeeze(-1), ny.gather(-1, k).squeeze(-1)
    sign = torch.where((ax - bx) * kx + (ay - by) * ky > 0, 1.0, -1.0).to(ax.dtype)
    return intersecting, will_intersect, mag * sign * kx, mag * sign * ky


def _upper_pairs(mask: torch.Tensor) -> torch.Tensor:
    """Indices (b, i, j) with i < j where `mask` [B, N, N] holds."""
    n = mask.shape[-1]
    upper = torch.ones(n, n, dtype=torch.bool, device=mask.device).triu(1)
    return (mask & upper).nonzero(as_tuple=True)


# -- the regulation ----------------------------------------------------------------------------------------------
def predict_along_route(lanes: Lanes, st: State, coords: geo.Coords, times: torch.Tensor):
    """`ControlledVehicle.predict_trajectory_constant_speed`: positions and headings at `times` [T], at constant
    speed along the remaining route, starting from the longitudinal coordinate in the *closest* lane."""
    s0, _ = coords.at(st.lane)
    lon = s0.unsqueeze(-1) + st.speed.unsqueeze(-1) * times  # [B, N, T]
    stage = st.stage.unsqueeze(-1).expand_as(lon).clone()
    route = st.route.unsqueeze(2).expand(*lon.shape, 3)
    for _ in range(2):  # walk at most two lanes ahead (the route has three)
        lane_len = lanes.length[route.gather(-1, stage.unsqueeze(-1)).squeeze(-1)]
        step_on = (stage < 2) & (lon > lane_len)
        lon = torch.where(step_on, lon - lane_len, lon)
        stage = stage + step_on.long()
    lane = lanes.take(route.gather(-1, stage.unsqueeze(-1)).squeeze(-1))
    px, py = geo.position(lane, lon)
    return px, py, geo.heading_at(lane, lon)


def regulate(lanes: Lanes, st: State, coords: geo.Coords) -> None:
    """`RegulatedRoad.enforce_road_rules` (YIELD_DURATION 0): release last round's yielders to the speed limit,
    then every lower-priority vehicle of a pair whose 3 s predictions overlap yields (target speed 0). Equal
    priorities: the one behind yields. The ego never yields (MDPVehicle; the accel ego ignores target speeds)."""
    st.target_speed = torch.where(st.yielding, torch.full_like(st.target_speed, geo.SPEED_LIMIT), st.target_speed)
    st.yielding = torch.zeros_like(st.yielding)
    times = PREDICTION_TIMES.to(device=st.x.device, dtype=st.x.dtype)
    px, py, ph = predict_along_route(lanes, st, coords, times)  # [B, N, T]
    both = st.alive.unsqueeze(2) & st.alive.unsqueeze(1)
    # candidates: predicted trajectories whose bounding boxes come within a length; then the per-time spherical
    # pre-check and the accurate rectangle test, on the candidates only
    lo_x, hi_x, lo_y, hi_y = px.amin(-1), px.amax(-1), py.amin(-1), py.amax(-1)
    gap_x = torch.maximum(lo_x.unsqueeze(2) - hi_x.unsqueeze(1), lo_x.unsqueeze(1) - hi_x.unsqueeze(2))
    gap_y = torch.maximum(lo_y.unsqueeze(2) - hi_y.unsqueeze(1), lo_y.unsqueeze(1) - hi_y.unsqueeze(2))
    b, i, j = _upper_pairs(both & (gap_x <= LENGTH) & (gap_y <= LENGTH))
    if b.numel() == 0:
        return
    near_t = ((px[b, i] - px[b, j]) ** 2 + (py[b, i] - py[b, j]) ** 2) <= LENGTH**2  # [P, T]
    pair, t = near_t.nonzero(as_tuple=True)  # the rectangle test only where the spheres touch
    bb, ii, jj = b[pair], i[pair], j[pair]
    xi, yi, hi, xj, yj, hj = px[bb, ii, t], py[bb, ii, t], ph[bb, ii, t], px[bb, jj, t], py[bb, jj, t], ph[bb, jj, t]
    box = (1.5 * LENGTH, 0.9 * WIDTH)
    hit = corners_inside(xi, yi, hi, *box, xj, yj, hj, *box) | corners_inside(xj, yj, hj, *box, xi, yi, hi, *box)
    conflict = torch.zeros(b.shape, dtype=torch.long, device=b.device).index_add_(0, pair, hit.long()) > 0
    b, i, j = b[conflict], i[conflict], j[conflict]
    pi, pj = lanes.priority[st.lane[b, i]], lanes.priority[st.lane[b, j]]
    ci, si = torch.cos(st.heading[b, i]), torch.sin(st.heading[b, i])
    cj, sj = torch.cos(st.heading[b, j]), torch.sin(st.heading[b, j])
    dxij, dyij = st.x[b, j] - st.x[b, i], st.y[b, j] - st.y[b, i]
    fd_i, fd_j = ci * dxij + si * dyij, cj * -dxij + sj * -dyij  # front_distance_to, as highway-env computes it
    # equal priorities: the first of the pair in highway-env's list (v1) yields if it is behind, else the other;
    # opposite straight lanes make this a near-tie, so the list order and the exact formula matter
    i_first = st.order[b, i] < st.order[b, j]
    i_yields = (pi < pj) | ((pi == pj) & torch.where(i_first, fd_i > fd_j, ~(fd_j > fd_i)))
    loser_b = b
    loser = torch.where(i_yields, i, j)
    yielding = torch.zeros_like(st.yielding)
    yielding[loser_b, loser] = True
    yielding[:, 0] = False
    st.yielding = yielding
    st.target_speed = torch.where(yielding, torch.zeros_like(st.target_speed), st.target_speed)


# -- one simulation frame ------------------------------------------------------------------------------------------
def frame(lanes: Lanes, st: State, dt: float, ego_mode: str, ego_present: bool = True,
          speed_range: tuple[float, float] = (0.0, 10.0), coords: geo.Coords | None = None,
          search: geo.SearchLanes | None = None) -> geo.Coords:
    """One `road.act()` + `road.step(dt)` in place. `ego_mode`: "accel" (AccelVehicle: held acceleration clipped to
    `speed_range`) or "meta" (MDPVehicle: P-control to its target speed). `coords`: the all-lane coordinates of the
    current positions, if known (the return value of the previous frame). `search`: where IDM looks for front
    vehicles (`geometry.search_lanes`; None: the own lane only, intersection-v0)."""
    coords = geo.all_lanes(lanes, st.x, st.y) if coords is None else coords
    # act: follow_road (switch to the next route lane 2.5 m before the end), then steering and acceleration
    n = st.x.shape[1]
    is_ego = torch.zeros(n, dtype=torch.bool, device=st.x.device)
    is_ego[0] = True
    target_id = st.route.gather(-1, st.stage.unsqueeze(-1)).squeeze(-1)
    s_t, _ = coords.at(target_id)
    advance = (st.alive & (~st.crashed | is_ego) & (st.stage < 2)
               & (s_t > lanes.length[target_id] - geo.VEHICLE_LENGTH / 2))
    st.stage = st.stage + advance.long()
    target_id = st.route.gather(-1, st.stage.unsqueeze(-1)).squeeze(-1)
    s_t, r_t = coords.at(target_id)
    steering = steering_control(lanes, target_id, s_t, r_t, st.heading, st.speed)
    acc = idm_acceleration(lanes, st, coords, target_id, search)
    if ego_present:
        if ego_mode == "accel":
            ego_acc = st.ego_accel
            lo, hi = speed_range
            ego_acc = torch.maximum(torch.minimum(ego_acc, (hi - st.speed[:, 0]) / dt), (lo - st.speed[:, 0]) / dt)
        else:
            ego_acc = KP_A * (st.target_speed[:, 0] - st.speed[:, 0])
        acc = torch.cat([ego_acc.unsqueeze(1), acc[:, 1:]], 1)

    # step: the regulation first (it changes target speeds, used from the next frame's act on)
    st.road_steps = st.road_steps + 1
    period = int(1 / dt / 2)  # RegulatedRoad.REGULATION_FREQUENCY = 2
    due = (st.road_steps % period) == 0
    if bool(due.any()):
        if bool(due.all()):
            regulate(lanes, st, coords)
        else:
            idx = due.nonzero(as_tuple=True)[0]
            sub = st.index(idx)
            regulate(lanes, sub, coords.index(idx))
            st.target_speed[idx], st.yielding[idx] = sub.target_speed, sub.yielding

    # kinematic bicycle (eqs. 22-27 in highway-env's form); crashed vehicles brake to a stop with straight wheels
    steering = torch.where(st.crashed, torch.zeros_like(steering), steering)
    acc = torch.where(st.crashed, -st.speed, acc)
    if ego_present:
        st.odometer = st.odometer + st.speed[:, 0].abs() * dt
    beta = torch.atan(0.5 * torch.tan(steering))
    live = st.alive
    nx = st.x + st.speed * torch.cos(st.heading + beta) * dt
    ny = st.y + st.speed * torch.sin(st.heading + beta) * dt
    nx = torch.where(st.has_impact, nx + st.impact_x, nx)
    ny = torch.where(st.has_impact, ny + st.impact_y, ny)
    st.crashed = st.crashed | (st.has_impact & live)
    st.has_impact = torch.zeros_like(st.has_impact)
    st.impact_x, st.impact_y = torch.zeros_like(st.impact_x), torch.zeros_like(st.impact_y)
    nh = st.heading + st.speed * torch.sin(beta) / (LENGTH / 2) * dt
    nv = st.speed + acc * dt
    st.x, st.y = torch.where(live, nx, st.x), torch.where(live, ny, st.y)
    st.heading, st.speed = torch.where(live, nh, st.heading), torch.where(live, nv, st.speed)
    coords = geo.all_lanes(lanes, st.x, st.y)
    st.lane = torch.where(live, geo.closest_lane(lanes, st.x, st.y, st.heading, coords), st.lane)
    collide(st, dt)  # moves nobody: the coordinates stay valid for the next frame
    return coords


def collide(st: State, dt: float) -> None:
    """`Road.step`'s pairwise `handle_collisions`: boxes intersecting now crash both vehicles; boxes that will
    intersect within dt get half the separating translation each, applied (and marked as a crash) next frame.
    Pre-check as highway-env's: distance > diagonal + speed * dt of the pair's first vehicle in the list skips it."""
    both = st.alive.unsqueeze(2) & st.alive.unsqueeze(1)
    d2 = (st.x.unsqueeze(2) - st.x.unsqueeze(1)) ** 2 + (st.y.unsqueeze(2) - st.y.unsqueeze(1)) ** 2
    first_speed = torch.where(st.order.unsqueeze(2) < st.order.unsqueeze(1), st.speed.unsqueeze(2),
                              st.speed.unsqueeze(1))
    reach = DIAGONAL + first_speed * dt
    b, i, j = _upper_pairs(both & (d2 <= reach**2))
    if b.numel() == 0:
        return
    # orient each pair as highway-env's loop does (a = the first in the list), so the push has its sign and axis
    swap = st.order[b, i] > st.order[b, j]
    i, j = torch.where(swap, j, i), torch.where(swap, i, j)
    ci, si, cj, sj = torch.cos(st.heading[b, i]), torch.sin(st.heading[b, i]), torch.cos(st.heading[b, j]), \
        torch.sin(st.heading[b, j])
    vi, vj = st.speed[b, i], st.speed[b, j]
    inter, will, tx, ty = sat_collision(st.x[b, i], st.y[b, i], st.heading[b, i], vi * ci, vi * si,
                                        st.x[b, j], st.y[b, j], st.heading[b, j], vj * cj, vj * sj, dt)
    crashed = st.crashed.clone()
    crashed[b[inter], i[inter]] = True
    crashed[b[inter], j[inter]] = True
    st.crashed = crashed
    if bool(will.any()):
        b, i, j, tx, ty = b[will], i[will], j[will], tx[will], ty[will]
        # a vehicle pushed by several neighbours keeps the push of the last pair in highway-env's loop order
        n = st.x.shape[1]
        loop_key = st.order[b, i] * 65536 + st.order[b, j]
        ends = torch.cat([b * n + i, b * n + j])
        keys = torch.cat([loop_key, loop_key])
        last = torch.full((st.x.numel(),), -1, dtype=torch.int64, device=st.x.device)
        last = last.scatter_reduce(0, ends, keys, reduce="amax")
        keep = keys == last[ends]
        push_x, push_y = torch.cat([tx / 2, -tx / 2])[keep], torch.cat([ty / 2, -ty / 2])[keep]
        flat = ends[keep]
        impact_x, impact_y, has = st.impact_x.clone().view(-1), st.impact_y.clone().view(-1), st.has_impact.clone()
        impact_x[flat], impact_y[flat] = push_x, push_y
        has.view(-1)[flat] = True
        st.impact_x, st.impact_y, st.has_impact = impact_x.view_as(st.x), impact_y.view_as(st.x), has
