"""Distances between segments, vectorised: the broad phase's bound of two capsules (their distance
itself is coal's, :mod:`graphcal.cell.check`). Metres."""

from __future__ import annotations

import numpy as np

from graphcal.robot.kinematics import row_norms


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distances (M,) m between the segments ``p1 -> q1`` and ``p2 -> q2`` (each (M, 3), m; a segment may be a
    point): the closest points' parameters clamped to the segments (Ericson, Real-Time Collision Detection,
    5.1.9), vectorised. The broad phase's bound of two capsules; their distance itself is coal's."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = np.einsum("ij,ij->i", d1, d1), np.einsum("ij,ij->i", d2, d2)
    b, c, f = np.einsum("ij,ij->i", d1, d2), np.einsum("ij,ij->i", d1, r), np.einsum("ij,ij->i", d2, r)
    tiny = 1e-24
    point1, point2 = a <= tiny, e <= tiny
    safe_a, safe_e = np.where(point1, 1.0, a), np.where(point2, 1.0, e)
    denom = a * e - b * b
    s = np.where(denom > tiny * np.maximum(a * e, tiny), np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0),
                                                                  0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0, np.clip(-c / safe_a, 0.0, 1.0), np.where(t > 1, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    s = np.where(point1, 0.0, np.where(point2, np.clip(-c / safe_a, 0.0, 1.0), s))
    t = np.where(point2, 0.0, np.where(point1, np.clip(f / safe_e, 0.0, 1.0), t))
    return row_norms(p1 + d1 * s[:, None] - p2 - d2 * t[:, None])


def point_distances(p1: np.ndarray, q1: np.ndarray, point: np.ndarray) -> np.ndarray:
    """:func:`segment_distances` of the segments ``p1 -> q1`` (M, 3) from the points ``point`` (M, 3), the same
    floating-point operations (its case of a second segment that is a point), fewer of them."""
    d1, r = q1 - p1, p1 - point
    a, c = np.einsum("ij,ij->i", d1, d1), np.einsum("ij,ij->i", d1, r)
    point1 = a <= 1e-24
    s = np.where(point1, 0.0, np.clip(-c / np.where(point1, 1.0, a), 0.0, 1.0))
    return row_norms(p1 + d1 * s[:, None] - point)
