"""The slot planner of the reference ECU v3: a path of arcs and straight lines into a parallel or a
perpendicular slot, with as many moves (changes of direction) as the slot needs. Standard library only.

Frame: the ECU's start frame (the rear-axle centre at the start at (0, 0), heading 0 along the
street). The slot lies beside the street on side `side` (+1 left, -1 right); the planner works on
the right side and mirrors (y -> -y, heading and curvature negated) for the left.

The slot as the ECU knows it (what a parking sensor system reports; the parameters slot_*): its
centre along the street `center`, the distance of its street-side edge from the start line
`offset`, its extent along the street `length` and into the kerb side `depth`, and the boundary
behind it (a curb, a wall, or the end of the free space) `curb_offset` beyond its far edge. The
planner treats everything beyond the slot's ends as occupied (neighbours may stand right at the
ends), so a plan keeps its margin from any neighbours outside the slot.

The goal pose: parallel, the car centred in the slot, heading along the street; perpendicular,
reversed in, centred, nose to the street.

The method is the reverse of leaving the slot ("escape planning"): from the goal, the car drives
out with full lock (the planning lock, `delta_max - steering_margin`) alternately forward and
backward, each move until its outline comes within `margin` of an obstacle, until a connection
(a straight line, then an arc of the lock turning to the street's heading and ending on the start
line: forward from the slot's side of the line, reversing from beyond it) leaves it free; each move may begin with a straight line (its length searched). The
parking path is that escape driven backwards, preceded by the straight line along the start
line from the start. Moves that do not lead out within MAX_MOVES are refused (`PlanError`).
"""
import math

from .geometry import advance, clearance, outline

PARALLEL, PERPENDICULAR = 1, 2
MAX_MOVES = 8          # the published acceptance figure for a parallel slot
STEP = 0.05          # m, sampling of the collision check along the path
EXIT_STEP = 0.2      # m, where along a move the connection out is tried
STRAIGHT_STEP = 0.1  # m, the straight lines searched at a move's start
FAR = 50.0


class PlanError(ValueError):
    pass


class Segment:
    """One piece of the path: driven in `direction` (+1 D, -1 R) for `length` metres of the
    rear axle's path with `curvature` (the steering's tan(delta)/L), from pose `start`."""
    __slots__ = ("direction", "curvature", "length", "start")

    def __init__(self, direction, curvature, length, start):
        self.direction, self.curvature, self.length, self.start = direction, curvature, length, tuple(start)

    def pose(self, s):
        """The pose after s metres (0 <= s <= length) of this segment."""
        return advance(self.start, self.direction * s, self.curvature)

    @property
    def end(self):
        return self.pose(self.length)

    def as_tuple(self):
        return (self.direction, self.curvature, self.length, *self.start)


def _inflate(rect, m):
    return (rect[0] - m, rect[1] - m, rect[2] + m, rect[3] + m)


def _hits(corners, rect):
    xs = [c[0] for c in corners]
    ys = [c[1] for c in corners]
    if max(xs) < rect[0] or min(xs) > rect[2] or max(ys) < rect[1] or min(ys) > rect[3]:
        return False
    # the car's own axes (the rectangle's are the bounding-box test above)
    for i in (0, 1):
        (x0, y0), (x1, y1) = corners[i], corners[i + 1]
        nx, ny = y0 - y1, x1 - x0
        pa = [nx * x + ny * y for x, y in corners]
        pb = [nx * x + ny * y for x, y in ((rect[0], rect[1]), (rect[2], rect[1]), (rect[2], rect[3]),
                                           (rect[0], rect[3]))]
        if max(pa) < min(pb) or max(pb) < min(pa):
            return False
    return True


class SlotPlanner:
    def __init__(self, kind, side, center, offset, length, depth, curb_offset, car_length, car_width,
                 rear_overhang, wheelbase, delta_max_deg, steering_margin_deg=3.0, margin=0.3):
        if kind not in (PARALLEL, PERPENDICULAR):
            raise PlanError(f"slot_kind = {kind}: 1 parallel, 2 perpendicular")
        self.kind, self.side = kind, 1 if side >= 0 else -1
        self.car = (car_length, car_width, rear_overhang)
        self.radius = wheelbase / math.tan(math.radians(delta_max_deg - steering_margin_deg))
        self.kappa = 1.0 / self.radius
        x0, x1 = center - 0.5 * length, center + 0.5 * length
        edge, far = -offset, -offset - depth
        wall = far - curb_offset
        self.slot = (x0, far, x1, edge)        # right side, canonical
        blocks = [(x0 - FAR, wall - 1.0, x0, edge), (x1, wall - 1.0, x1 + FAR, edge),
                  (x0 - FAR, wall - 5.0, x1 + FAR, wall)]
        self.blocks, self.margin = blocks, margin
        self.obstacles = [_inflate(b, margin) for b in blocks]
        half = 0.5 * car_length - rear_overhang
        if kind == PARALLEL:
            self.goal = (center - half, 0.5 * (edge + far), 0.0)
            # forward moves out turn left (towards the street), reverse moves right
            self.k_forward = self.kappa
        else:
            self.goal = (center, 0.5 * (edge + far) - half, 0.5 * math.pi)
            self.k_forward = -self.kappa
        if self._blocked(self.goal):
            raise PlanError("the car does not fit in the slot with the planning margin")

    # -- collision ------------------------------------------------------------------------------
    def _blocked(self, pose):
        corners = outline(pose, *self.car)
        return any(_hits(corners, r) and clearance(corners, b) < self.margin
                   for r, b in zip(self.obstacles, self.blocks))

    def _free_length(self, pose, direction, curvature, limit):
        """How far the car can move from `pose` (in `direction`, with `curvature`) before its
        outline comes within the margin of an obstacle, up to `limit`."""
        s = 0.0
        while s < limit:
            nxt = min(s + STEP, limit)
            if self._blocked(advance(pose, direction * nxt, curvature)):
                return s
            s = nxt
        return limit

    # -- the connection to the start line ----------------------------------------------------------
    def _connection(self, pose, direction=1):
        """Segments from `pose` to heading 0 on the start line, or None if there is none free of
        obstacles: forward (from below the line: a straight line, then the lock turning right) or
        in reverse (from beyond it: a straight line back, then the lock turning left, reversing)."""
        x, y, psi = pose
        rise = -direction * y
        if not 0.05 < psi < math.pi - 0.05 or rise <= 0.0:
            return None
        c = 1.0 - math.cos(psi)
        if rise < self.radius * c:
            return None               # the arc of the lock would overshoot the start line
        straight = (rise - self.radius * c) / math.sin(psi)
        segs = []
        p = pose
        for curvature, length in ((0.0, straight), (-direction * self.kappa, self.radius * psi)):
            if length <= 1e-9:
                continue
            if self._free_length(p, direction, curvature, length) < length:
                return None
            segs.append(Segment(direction, curvature, length, p))
            p = segs[-1].end
        return segs

    # -- the escape ---------------------------------------------------------------------------------
    def _exit(self, pose, direction, curvature):
        """The way out from `pose` by a move in `direction` (a straight line, searched, then the
        arc) from a point of which a connection is free: in the same direction (one move out), or
        else in the other (the connection a move of its own). The moves (lists of segments), or
        None; the fewest moves, then the shortest."""
        free_straight = self._free_length(pose, direction, 0.0, 8.0)
        best, d = None, 0.0
        while d <= free_straight + 1e-9:
            start = advance(pose, direction * d, 0.0)
            arc_limit = self._free_length(start, direction, curvature, 0.5 * math.pi * self.radius)
            s = 0.0
            while s <= arc_limit + 1e-9:
                here = advance(start, direction * s, curvature)
                segs = [g for g in (Segment(direction, 0.0, d, pose), Segment(direction, curvature, s, start))
                        if g.length > 1e-9]
                for n, conn_dir in ((1, direction), (2, -direction)):
                    if best is not None and (n, d + s) >= best[0][:2]:
                        continue
                    conn = self._connection(here, conn_dir)
                    if conn is not None and (n == 1 or segs):
                        moves = [segs + conn] if n == 1 else [segs, conn]
                        best = ((n, d + s), moves)
                s += EXIT_STEP
            d += STRAIGHT_STEP
        return None if best is None else best[1]

    def _moves(self, pose, direction, curvature):
        """Moves from `pose` that do not lead out: all the straight line there is, the arc to the
        margin, and straight lines of half and all of the free length then the arc."""
        free_straight = self._free_length(pose, direction, 0.0, 8.0)
        options = []
        for d, arc in ((free_straight, False), (0.0, True), (0.5 * free_straight, True), (free_straight, True)):
            start = advance(pose, direction * d, 0.0)
            a = self._free_length(start, direction, curvature, 0.5 * math.pi * self.radius) if arc else 0.0
            segs = [g for g in (Segment(direction, 0.0, d, pose), Segment(direction, curvature, a, start))
                    if g.length > 1e-9]
            if sum(g.length for g in segs) >= 0.05:
                options.append(segs)
        return options

    def _cached(self, what, pose, direction, curvature):
        """_exit or _moves, once per pose and direction (the iterative deepening revisits them)."""
        key = (what, round(pose[0], 6), round(pose[1], 6), round(pose[2], 8), direction)
        if key not in self._cache:
            self._cache[key] = getattr(self, what)(pose, direction, curvature)
        return self._cache[key]

    def _search(self, pose, direction, depth):
        """Moves (the last one out) of at most `depth` moves, the first in `direction`, or None."""
        curvature = self.k_forward if direction > 0 else -self.k_forward
        out = self._cached("_exit", pose, direction, curvature)
        if out is not None and len(out) <= depth:
            return out
        if depth <= 1:
            return None
        for segs in self._cached("_moves", pose, direction, curvature):
            rest = self._search(segs[-1].end, -direction, depth - 1)
            if rest is not None:
                return [segs] + rest
        return None

    def _escape(self):
        self._cache = {}
        for depth in range(1, MAX_MOVES + 1):
            for first in (1, -1):
                found = self._search(self.goal, first, depth)
                if found is not None:
                    return found
        return None

    def plan(self):
        """The parking path: a list of moves, each a list of Segments of one direction, in the
        start frame (the side mirrored in)."""
        best = self._escape()
        if best is None:
            raise PlanError(f"no path into the slot within {MAX_MOVES} moves")
        # driven backwards: each segment reversed, the moves in reverse order
        moves = [[Segment(-s.direction, s.curvature, s.length, s.end) for s in reversed(m)] for m in reversed(best)]
        first_pose = moves[0][0].start
        lead = Segment(-1 if first_pose[0] < 0 else 1, 0.0, abs(first_pose[0]), (0.0, 0.0, 0.0))
        if lead.length > 1e-6:
            if lead.direction == moves[0][0].direction:
                moves[0].insert(0, lead)
            else:
                moves.insert(0, [lead])
        return [[self._mirror(s) for s in m if s.length > 1e-9] for m in moves]

    def goal_pose(self):
        """The goal in the start frame (the side mirrored in)."""
        x, y, psi = self.goal
        return (x, -y, -psi) if self.side > 0 else self.goal

    def _mirror(self, seg):
        if self.side > 0:
            return Segment(seg.direction, -seg.curvature, seg.length,
                           (seg.start[0], -seg.start[1], -seg.start[2]))
        return seg
