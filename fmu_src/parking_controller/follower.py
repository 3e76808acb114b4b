"""The reference ECU v3's path follower: the rear axle on the planned path, forwards and
backwards (a linear controller of the rear axle's lateral and heading deviation, the kinematic
single track's exact error dynamics along the travelled distance u). Standard library only.

With e the lateral deviation of the rear-axle centre (left of the path > 0), e_psi the heading
deviation and d = +1 / -1 the direction of travel, de/du = d sin(e_psi) and de_psi/du = d (kappa -
kappa_ref): the curvature

    kappa = kappa_ref(s + preview) - e / l^2 - 2 zeta d e_psi / l

makes e'' + (2 zeta / l) e' + e / l^2 = 0 in u, whichever the direction (reversing needs no other
law for the rear axle). kappa_ref is taken `preview` ahead, |v| times `path_preview_time` (the
steering's rate limit takes that long to follow the path's curvature steps); the steering request
is atan(L kappa) within +-max_steering_angle.

The path: the planner's moves (planner.Segment lists), the current one given each step; the
deviations are from the nearest point of the current move (the move extended beyond its ends
along its first and last segments), found near the last one (the path may come back near itself).
"""
import math

from .geometry import advance


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _project(seg, pose):
    """(s, e, e_psi) of `pose` on segment `seg` (s unclamped: along its line or circle)."""
    x0, y0, psi0 = seg.start
    x, y, psi = pose
    d = seg.direction
    if abs(seg.curvature) < 1e-9:
        c, s_ = math.cos(psi0), math.sin(psi0)
        along = (x - x0) * c + (y - y0) * s_
        lateral = -(x - x0) * s_ + (y - y0) * c
        return d * along, lateral, _wrap(psi - psi0)
    r = 1.0 / seg.curvature
    cx, cy = x0 - r * math.sin(psi0), y0 + r * math.cos(psi0)
    phi0 = math.atan2(y0 - cy, x0 - cx)
    phi = math.atan2(y - cy, x - cx)
    dphi = _wrap(phi - phi0)
    s = dphi * r * d                       # travel along the segment in its direction
    dist = math.hypot(x - cx, y - cy)
    lateral = (abs(r) - dist) * (1.0 if r > 0 else -1.0)
    heading = psi0 + d * s * seg.curvature
    return s, lateral, _wrap(psi - heading)


class PathFollower:
    def __init__(self, moves, wheelbase, max_steering_deg, length_scale=1.2, damping=0.8, preview_time=0.5):
        self.moves = moves
        self.wheelbase = wheelbase
        self.delta_max = math.radians(max_steering_deg)
        self.l, self.zeta, self.preview_time = length_scale, damping, preview_time
        self.move = -1
        self.s = 0.0                  # progress along the current move (m)
        self.lateral_deviation = 0.0  # m, the rear-axle centre left of the path > 0
        self.heading_deviation = 0.0  # rad
        self.steering_request = 0.0   # deg

    def _locate(self, move, pose):
        """(s along the move, e, e_psi) of the nearest point of the move near the last progress."""
        segs = self.moves[move]
        best, offset = None, 0.0
        for i, seg in enumerate(segs):
            s_raw, e, ep = _project(seg, pose)
            lo = -math.inf if i == 0 else 0.0
            hi = math.inf if i == len(segs) - 1 else seg.length
            s = min(max(s_raw, lo), hi)
            p = advance(seg.start, seg.direction * s, seg.curvature)
            dist = math.hypot(p[0] - pose[0], p[1] - pose[1])
            total = offset + s
            score = dist + 0.5 * max(0.0, abs(total - self.s) - 0.5)   # near the last progress
            if best is None or score < best[0]:
                best = (score, total, e, ep)
            offset += seg.length
        return best[1:]

    def curvature_at(self, move, s):
        segs, offset = self.moves[move], 0.0
        for seg in segs:
            if s < offset + seg.length:
                return seg.curvature
            offset += seg.length
        return segs[-1].curvature

    def step(self, move, pose, speed):
        """The steering request (deg) for the car at `pose` moving at `speed` on move `move`;
        updates the progress and the deviations."""
        if move != self.move:
            self.move, self.s = move, 0.0
        self.s, e, ep = self._locate(move, pose)
        self.lateral_deviation, self.heading_deviation = e, ep
        d = self.moves[move][0].direction
        k_ref = self.curvature_at(move, max(self.s, 0.0) + abs(speed) * self.preview_time)
        kappa = k_ref - e / self.l ** 2 - 2.0 * self.zeta * d * ep / self.l
        delta = math.atan(self.wheelbase * kappa)
        self.steering_request = math.degrees(min(max(delta, -self.delta_max), self.delta_max))
        return self.steering_request

    STATE = ("move", "s", "lateral_deviation", "heading_deviation", "steering_request")

    def snapshot(self):
        return {k: getattr(self, k) for k in self.STATE}

    def restore(self, snap):
        if set(snap) != set(self.STATE):
            raise ValueError("not a state of this follower")
        for k in self.STATE:
            setattr(self, k, snap[k])
