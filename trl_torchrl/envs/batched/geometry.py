"""highway-env's four-way intersection (`IntersectionEnv._make_road`) as a table of 20 lanes in tensors.

Lane `5 * c + k` is lane kind `k` added at corner `c` (0 south, 1 west, 2 north, 3 east), in highway-env's order:
k = 0 incoming `o{c} -> ir{c}`, 1 right turn `ir{c} -> il{c-1}`, 2 left turn `ir{c} -> il{c+1}`, 3 straight
`ir{c} -> il{c+2}`, 4 exit `il{c-1} -> o{c-1}`. That is also the order in which highway-env's
`get_closest_lane_index` visits the lanes.

All lane functions take per-element lane parameters (`Lanes.take(idx)`) and evaluate both lane types, keeping
the right one with `where`: no branching, any batch shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch

LANE_WIDTH = 4.0
SPEED_LIMIT = 10.0
VEHICLE_LENGTH = 5.0  # AbstractLane.VEHICLE_LENGTH: on_lane / after_end margins
N_LANES = 20
IN, RIGHT, LEFT, STRAIGHT, EXIT = range(5)
TURN_OF_TASK = {"right": RIGHT, "left": LEFT, "straight": STRAIGHT}


def wrap_to_pi(x: torch.Tensor) -> torch.Tensor:
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi  # Python-style modulo, as utils.wrap_to_pi


def destination_corner(origin: torch.Tensor | int, turn: torch.Tensor | int):
    """Exit corner of a route entering at `origin` and taking turn kind `turn` (RIGHT, LEFT or STRAIGHT)."""
    shift = {RIGHT: 3, LEFT: 1, STRAIGHT: 2}
    if isinstance(turn, int):
        return (origin + shift[turn]) % 4
    return (origin + torch.where(turn == RIGHT, 3, torch.where(turn == LEFT, 1, 2))) % 4


def route_lanes(origin, turn):
    """The three lane ids of a route: incoming, turn, exit (the exit into o{d} is added at corner d + 1)."""
    dest = destination_corner(origin, turn)
    return 5 * origin + IN, 5 * origin + turn, 5 * ((dest + 1) % 4) + EXIT


def lane_nodes(lane_id: int) -> tuple[str, str]:
    """The (from, to) nodes of a lane id in highway-env's road network (`o{c}`, `ir{c}`, `il{c}`)."""
    c, k = divmod(lane_id, 5)
    if k == IN:
        return f"o{c}", f"ir{c}"
    if k == EXIT:
        return f"il{(c - 1) % 4}", f"o{(c - 1) % 4}"
    return f"ir{c}", f"il{destination_corner(c, k)}"


@dataclass
class SearchLanes:
    """The lanes `Road.neighbour_vehicles` searches for the front vehicle on lane i, in its order: row i of `ids`
    (`valid` marks the entries; padding repeats the lane), with the offset `offset` that maps a search lane's
    longitudinal coordinate into lane i's. highway-env 1.12 (`intersection-v0`) searches lane i alone; with
    `neighbour_vehicles_connected_lanes` (`intersection-v2`) also the lanes lane i's end leads to (offset: lane i's
    length) and then those that lead to its start (offset: minus their length); each vehicle counts on the first
    search lane it is on."""

    ids: torch.Tensor  # [20, E] int64
    offset: torch.Tensor  # [20, E]
    valid: torch.Tensor  # [20, E] bool


def search_lanes(lanes: Lanes, connected: bool) -> SearchLanes:
    """The search lanes of every lane, as `Road.neighbour_vehicles` orders them (lane ids follow the network's
    iteration order, so 'in the graph's order' is 'by id')."""
    nodes = [lane_nodes(i) for i in range(N_LANES)]
    rows = []
    for i, (start, end) in enumerate(nodes):
        row = [(i, 0.0)]
        if connected:
            row += [(j, float(lanes.length[i])) for j in range(N_LANES) if nodes[j][0] == end]
            row += [(j, -float(lanes.length[j])) for j in range(N_LANES) if nodes[j][1] == start]
        rows.append(row)
    width = max(len(r) for r in rows)
    ids = torch.tensor([[j for j, _ in r] + [i] * (width - len(r)) for i, r in enumerate(rows)])
    offset = torch.tensor([[o for _, o in r] + [0.0] * (width - len(r)) for r in rows], dtype=torch.float64)
    valid = torch.tensor([[True] * len(r) + [False] * (width - len(r)) for r in rows])
    dev = lanes.length.device
    return SearchLanes(ids.to(dev), offset.to(device=dev, dtype=lanes.length.dtype), valid.to(dev))


_VECTORS = ("start", "direction", "center")


@dataclass
class Lanes:
    """Per-lane parameters; straight lanes use start/direction/length/heading, arcs center/radius/phase/sense."""

    circular: torch.Tensor  # bool
    start: torch.Tensor  # [..., 2]
    direction: torch.Tensor  # [..., 2] unit vector (straight)
    length: torch.Tensor
    heading: torch.Tensor  # straight lanes' constant heading
    center: torch.Tensor  # [..., 2]
    radius: torch.Tensor
    start_phase: torch.Tensor
    sense: torch.Tensor  # +1 clockwise (in highway-env's sense), -1 otherwise
    priority: torch.Tensor  # int64
    is_exit: torch.Tensor  # bool: an `il -> o` lane (arrival and removal tests)

    def take(self, idx: torch.Tensor) -> Lanes:
        return Lanes(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    def unsqueeze(self) -> Lanes:
        """Add a trailing broadcast dim (e.g. each vehicle's lane against all vehicles' positions)."""
        return Lanes(**{f.name: getattr(self, f.name).unsqueeze(-2 if f.name in _VECTORS else -1)
                        for f in fields(self)})

    def to(self, device=None, dtype=None) -> Lanes:
        out = {}
        for f in fields(self):
            t = getattr(self, f.name)
            out[f.name] = t.to(device=device, dtype=dtype if t.is_floating_point() else None)
        return Lanes(**out)


def build_lanes(device=None, dtype=torch.float32) -> Lanes:
    """The 20 lanes, computed as `_make_road` does (float64, then cast)."""
    w = LANE_WIDTH
    right_r = w + 5
    left_r = right_r + w
    outer = right_r + w / 2
    access = 100.0
    rows = []
    for corner in range(4):
        a = math.radians(90 * corner)
        rot = torch.tensor([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]], dtype=torch.float64)
        prio = 3 if corner % 2 else 1

        def v(x, y, rot=rot):
            return rot @ torch.tensor([x, y], dtype=torch.float64)

        rows.append(("s", v(w / 2, access + outer), v(w / 2, outer), prio, False))
        rows.append(("c", v(outer, outer), right_r, a + math.pi, a + 1.5 * math.pi, True, prio))
        rows.append(("c", v(-left_r + w / 2, left_r - w / 2), left_r, a, a - 0.5 * math.pi, False, prio - 1))
        rows.append(("s", v(w / 2, outer), v(w / 2, -outer), prio, False))
        rows.append(("s", v(outer, w / 2), v(access + outer, w / 2), prio, True))  # exit: end -> start, flipped
    cols: dict[str, list] = {f.name: [] for f in fields(Lanes)}
    zero2 = torch.zeros(2, dtype=torch.float64)
    for row in rows:
        if row[0] == "s":
            _, start, end, prio, is_exit = row
            d = end - start
            length = torch.linalg.norm(d)
            vals = {"circular": False, "start": start, "direction": d / length, "length": length,
                    "heading": torch.atan2(d[1], d[0]), "center": zero2, "radius": 1.0, "start_phase": 0.0,
                    "sense": 1.0, "priority": prio, "is_exit": is_exit}
        else:
            _, center, radius, p0, p1, clockwise, prio = row
            sense = 1.0 if clockwise else -1.0
            vals = {"circular": True, "start": zero2, "direction": zero2, "length": radius * (p1 - p0) * sense,
                    "heading": 0.0, "center": center, "radius": float(radius), "start_phase": p0, "sense": sense,
                    "priority": prio, "is_exit": False}
        for k, val in vals.items():
            cols[k].append(torch.as_tensor(val, dtype=torch.float64) if not isinstance(val, bool) else val)
    lanes = Lanes(
        circular=torch.tensor(cols["circular"]),
        start=torch.stack(cols["start"]), direction=torch.stack(cols["direction"]),
        length=torch.stack(cols["length"]), heading=torch.stack(cols["heading"]),
        center=torch.stack(cols["center"]), radius=torch.stack(cols["radius"]),
        start_phase=torch.stack(cols["start_phase"]), sense=torch.stack(cols["sense"]),
        priority=torch.tensor([int(p) for p in cols["priority"]]), is_exit=torch.tensor(cols["is_exit"]),
    )
    return lanes.to(device=device, dtype=dtype)


def local_coordinates(lane: Lanes, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(longitudinal, lateral) of world points in their lanes (`StraightLane` / `CircularLane.local_coordinates`)."""
    dx, dy = x - lane.start[..., 0], y - lane.start[..., 1]
    ux, uy = lane.direction[..., 0], lane.direction[..., 1]
    s_straight, r_straight = dx * ux + dy * uy, -dx * uy + dy * ux
    cx, cy = x - lane.center[..., 0], y - lane.center[..., 1]
    phi = lane.start_phase + wrap_to_pi(torch.atan2(cy, cx) - lane.start_phase)
    s_arc = lane.sense * (phi - lane.start_phase) * lane.radius
    r_arc = lane.sense * (lane.radius - torch.sqrt(cx * cx + cy * cy))
    return torch.where(lane.circular, s_arc, s_straight), torch.where(lane.circular, r_arc, r_straight)


def heading_at(lane: Lanes, s: torch.Tensor) -> torch.Tensor:
    phi = lane.sense * s / lane.radius + lane.start_phase
    return torch.where(lane.circular, phi + 0.5 * math.pi * lane.sense, lane.heading.expand_as(phi))


def position(lane: Lanes, s: torch.Tensor, r: torch.Tensor | float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    ux, uy = lane.direction[..., 0], lane.direction[..., 1]
    xs, ys = lane.start[..., 0] + s * ux - r * uy, lane.start[..., 1] + s * uy + r * ux
    phi = lane.sense * s / lane.radius + lane.start_phase
    rad = lane.radius - r * lane.sense
    xa, ya = lane.center[..., 0] + rad * torch.cos(phi), lane.center[..., 1] + rad * torch.sin(phi)
    return torch.where(lane.circular, xa, xs), torch.where(lane.circular, ya, ys)


def on_lane(lane: Lanes, s: torch.Tensor, r: torch.Tensor, margin: float = 0.0) -> torch.Tensor:
    return (r.abs() <= LANE_WIDTH / 2 + margin) & (s >= -VEHICLE_LENGTH) & (s < lane.length + VEHICLE_LENGTH)


@dataclass
class Coords:
    """Every vehicle's local coordinates in all 20 lanes ([..., 20]), computed once per frame and shared by the
    controllers, IDM, the regulation and the closest-lane lookup (gathers replace per-pair lane maths). Columns are
    in `ids` order (straight lanes, then arcs: no reordering copy); `col` maps a lane id to its column."""

    s: torch.Tensor
    r: torch.Tensor
    lane_heading: torch.Tensor  # lane heading at s
    col: torch.Tensor  # [20] lane id -> column
    ids: torch.Tensor  # [20] column -> lane id

    def at(self, lane_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(s, r) of each vehicle in its own lane `lane_ids` (shaped like the vehicles)."""
        idx = self.col[lane_ids].unsqueeze(-1)
        return self.s.gather(-1, idx).squeeze(-1), self.r.gather(-1, idx).squeeze(-1)

    def pairwise(self, lane_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(s, r) [B, N(i), N(j)] of every vehicle j in the lane `lane_ids[b, i]` of vehicle i."""
        idx = self.col[lane_ids].unsqueeze(-1).expand(*lane_ids.shape, lane_ids.shape[-1])
        return self.s.transpose(1, 2).gather(1, idx), self.r.transpose(1, 2).gather(1, idx)

    def index(self, idx) -> Coords:
        return Coords(self.s[idx], self.r[idx], self.lane_heading[idx], self.col, self.ids)

    def column(self, lane_ids: torch.Tensor, rows: tuple) -> tuple[torch.Tensor, torch.Tensor]:
        """(s, r) [P, N] of every vehicle of scene rows[0] in the lane `lane_ids` [P]."""
        n = self.s.shape[-2]
        idx = self.col[lane_ids].view(-1, 1, 1).expand(-1, n, 1)
        return self.s[rows[0]].gather(-1, idx).squeeze(-1), self.r[rows[0]].gather(-1, idx).squeeze(-1)


def _split(lanes: Lanes) -> dict:
    """The straight and arc lanes' parameters as flat tensors, cached on the table (all_lanes runs every frame)."""
    cached = getattr(lanes, "_split_cache", None)
    if cached is None:
        straight = (~lanes.circular).nonzero(as_tuple=True)[0]
        arcs = lanes.circular.nonzero(as_tuple=True)[0]
        st, ar = lanes.take(straight), lanes.take(arcs)
        cached = {"sx": st.start[:, 0], "sy": st.start[:, 1], "ux": st.direction[:, 0], "uy": st.direction[:, 1],
                  "heading": st.heading, "cx": ar.center[:, 0], "cy": ar.center[:, 1], "phase": ar.start_phase,
                  "sense": ar.sense, "radius": ar.radius, "ids": torch.cat([straight, arcs]),
                  "col": torch.argsort(torch.cat([straight, arcs]))}
        cached["length"] = lanes.length[cached["ids"]]
        lanes._split_cache = cached
    return cached


def all_lanes(lanes: Lanes, x: torch.Tensor, y: torch.Tensor) -> Coords:
    """Local coordinates of points `x, y` [...] in all lanes: straight lanes by projection, arcs by angle (only
    the 8 arcs pay for atan2)."""
    p = _split(lanes)
    xs, ys = x.unsqueeze(-1), y.unsqueeze(-1)
    dx, dy = xs - p["sx"], ys - p["sy"]
    s_s, r_s = dx * p["ux"] + dy * p["uy"], dy * p["ux"] - dx * p["uy"]
    cx, cy = xs - p["cx"], ys - p["cy"]
    phi = p["phase"] + wrap_to_pi(torch.atan2(cy, cx) - p["phase"])
    s_a = p["sense"] * (phi - p["phase"]) * p["radius"]
    r_a = p["sense"] * (p["radius"] - torch.sqrt(cx * cx + cy * cy))
    h_a = phi + 0.5 * math.pi * p["sense"]
    s, r = torch.cat([s_s, s_a], -1), torch.cat([r_s, r_a], -1)
    h = torch.cat([p["heading"].expand_as(s_s), h_a], -1)
    return Coords(s, r, h, p["col"], p["ids"])


def heading_at_ids(lanes: Lanes, ids: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """`heading_at` of lanes given by id, gathering only the parameters it needs."""
    sense, radius, phase = lanes.sense[ids], lanes.radius[ids], lanes.start_phase[ids]
    phi = sense * s / radius + phase
    return torch.where(lanes.circular[ids], phi + 0.5 * math.pi * sense, lanes.heading[ids])


def closest_lane(lanes: Lanes, x: torch.Tensor, y: torch.Tensor, heading: torch.Tensor,
                 coords: Coords | None = None) -> torch.Tensor:
    """`RoadNetwork.get_closest_lane_index`: argmin over all 20 lanes of |lat| + distance past the ends +
    |heading error| (`distance_with_heading`). Returns lane ids shaped like `x`."""
    c = all_lanes(lanes, x, y) if coords is None else coords
    angle = wrap_to_pi(heading.unsqueeze(-1) - c.lane_heading).abs()
    dist = c.r.abs() + (c.s - _split(lanes)["length"]).clamp(min=0) + (-c.s).clamp(min=0) + angle
    # columns are straight lanes then arcs: an exact tie (measure zero) may resolve differently than by id
    return c.ids[dist.argmin(-1)]
