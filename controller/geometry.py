"""Closest points between a line segment and the work cell's primitive solids (SI, metres).

Every function returns ``(distance, point_on_segment, point_on_solid)``: ``distance`` is the
Euclidean gap between the segment and the solid's *surface* (negative inside, for the sphere and
the capsule the depth of penetration; for the box 0 when touching or inside), the two points are
(3,) arrays where the gap is smallest. A segment is its end points ``a``, ``b`` (3,); a link is a
capsule, i.e. a segment with a radius, so its clearance is ``distance - link_radius``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["closest_segment_segment", "segment_box", "segment_capsule", "segment_sphere"]


def _closest_on_segment(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom <= 0.0 else min(max(float((p - a) @ ab) / denom, 0.0), 1.0)
    return a + t * ab


def closest_segment_segment(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (3,), (3,) of segments p1–q1 and p2–q2 (the clamped two-parameter
    minimisation of |p1 + s d1 − p2 − t d2|, s, t in [0, 1])."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-15
    if a <= eps and e <= eps:
        return p1.copy(), p2.copy()
    if a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= eps:
            t, s = 0.0, min(max(-c / a, 0.0), 1.0)
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return p1 + s * d1, p2 + t * d2


def segment_sphere(
    a: np.ndarray, b: np.ndarray, center: np.ndarray, radius: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """Gap between segment a–b and a sphere (``center`` (3,), ``radius`` m)."""
    p = _closest_on_segment(a, b, center)
    d = p - center
    norm = math.sqrt(float(d @ d))
    direction = d / norm if norm > 0.0 else np.array([0.0, 0.0, 1.0])
    return norm - radius, p, center + radius * direction


def segment_capsule(
    a: np.ndarray, b: np.ndarray, c0: np.ndarray, c1: np.ndarray, radius: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """Gap between segment a–b and a capsule (axis c0–c1 (3,), ``radius`` m)."""
    p, q = closest_segment_segment(a, b, c0, c1)
    d = p - q
    norm = math.sqrt(float(d @ d))
    direction = d / norm if norm > 0.0 else np.array([0.0, 0.0, 1.0])
    return norm - radius, p, q + radius * direction


def _point_box(p_local: np.ndarray, half: np.ndarray) -> np.ndarray:
    return np.clip(p_local, -half, half)


def segment_box(
    a: np.ndarray, b: np.ndarray, center: np.ndarray, rotation: np.ndarray, half: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Gap between segment a–b and an oriented box (``center`` (3,), ``rotation`` (3, 3) box →
    base, ``half`` (3,) half edge lengths, m). The distance from a point to a convex set is a
    convex function of the point, hence of the segment parameter: golden-section search on it
    (to 1e-9 of the segment), then the exact box point."""
    la = rotation.T @ (a - center)
    lb = rotation.T @ (b - center)
    d = lb - la

    def gap(t: float) -> float:
        p = la + t * d
        return float(np.sum((p - np.clip(p, -half, half)) ** 2))

    lo, hi = 0.0, 1.0
    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = gap(x1), gap(x2)
    while hi - lo > 1e-9:
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = gap(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = gap(x2)
    candidates = (0.0, 1.0, 0.5 * (lo + hi))
    t = min(candidates, key=gap)
    p_local = la + t * d
    q_local = _point_box(p_local, half)
    dist = math.sqrt(gap(t))
    return dist, center + rotation @ p_local, center + rotation @ q_local
