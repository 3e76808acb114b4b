"""Plane geometry of a parking manoeuvre: poses, the car's outline, clearance between the outline
and rectangles, motion along arcs and straight lines. Shared by the planner (planner.py, in the
controller FMU) and the harness's metrics, which measure a run's clearance with the same outline.
Standard library only.

A pose is (x, y, psi): the rear-axle centre in metres and the heading in radians, in a frame in the
road plane. The car's outline is a rectangle from `rear_overhang` behind the rear axle to
`length - rear_overhang` ahead of it, `width` wide, centred on the car's axis. A rectangle
(obstacle) is axis-aligned: (x_min, y_min, x_max, y_max).
"""
import math


def advance(pose, distance, curvature):
    """The pose after moving `distance` (signed: < 0 reversing) along the car's axis with the
    rear axle on a path of `curvature` (1/m, > 0 turning left when driving forward)."""
    x, y, psi = pose
    if abs(curvature) < 1e-12:
        return (x + distance * math.cos(psi), y + distance * math.sin(psi), psi)
    psi2 = psi + distance * curvature
    return (x + (math.sin(psi2) - math.sin(psi)) / curvature,
            y - (math.cos(psi2) - math.cos(psi)) / curvature, psi2)


def outline(pose, length, width, rear_overhang):
    """The four corners of the car's outline at `pose`, counter-clockwise from the rear right."""
    x, y, psi = pose
    c, s = math.cos(psi), math.sin(psi)
    back, front, half = -rear_overhang, length - rear_overhang, 0.5 * width
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in ((back, -half), (front, -half),
                                                                (front, half), (back, half))]


def _corners(rect):
    x0, y0, x1, y1 = rect
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _segment_distance(p, a, b):
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    n = dx * dx + dy * dy
    t = 0.0 if n == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / n))
    return math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)


def _overlap(poly_a, poly_b):
    """Separating-axis test of two convex polygons: True if they intersect."""
    for poly in (poly_a, poly_b):
        for i, (x0, y0) in enumerate(poly):
            x1, y1 = poly[(i + 1) % len(poly)]
            nx, ny = y0 - y1, x1 - x0
            pa = [nx * x + ny * y for x, y in poly_a]
            pb = [nx * x + ny * y for x, y in poly_b]
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True


def clearance(corners, rect):
    """Distance between the convex polygon `corners` and the rectangle `rect`; < 0 (-1) where
    they overlap."""
    other = _corners(rect)
    if _overlap(corners, other):
        return -1.0
    best = math.inf
    for poly, points in ((corners, other), (other, corners)):
        for i, a in enumerate(poly):
            b = poly[(i + 1) % len(poly)]
            for p in points:
                best = min(best, _segment_distance(p, a, b))
    return best


def min_clearance(corners, rects):
    return min((clearance(corners, r) for r in rects), default=math.inf)
