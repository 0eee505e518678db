"""How walls are drawn (metres): the pieces a wall type's drawing returns, which the recording logs and
the VTK output writes, and the checked readers of a wall dict they share (NumPy only).

A drawing raises ValueError whose message starts with ``what`` (the wall and its type)."""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .frames import unit

CIRCLE_SEGMENTS = 64
GENERATORS = 16


@dataclasses.dataclass(frozen=True)
class WallMesh:
    """A wall's surface as triangles (metres), all facing ``normal``, or each vertex its own normal."""
    vertices: np.ndarray   # (m, 3)
    triangles: np.ndarray  # (k, 3) vertex indices
    normal: np.ndarray     # (3,), or (m, 3) per vertex

    def vertex_normals(self) -> np.ndarray:
        """(m, 3): each vertex's normal."""
        return np.broadcast_to(self.normal, self.vertices.shape)


@dataclasses.dataclass(frozen=True)
class WallLines:
    """A wall drawn as polylines (metres): rims and generators of a cylinder or a cone, edges."""
    strips: list


QUAD = np.array([[0, 1, 2], [0, 2, 3]])


# ------------------------------------------------------------------ checked readers of a wall dict
def number(w: Mapping, key: str, what: str, *, positive: bool = True) -> float:
    if key not in w:
        raise ValueError(f"{what}: missing key {key!r}")
    try:
        x = float(w[key])
    except (TypeError, ValueError):
        raise ValueError(f"{what}: {key!r} must be a number, got {w[key]!r}") from None
    if not math.isfinite(x) or (positive and x <= 0):
        raise ValueError(f"{what}: {key!r} must be a positive number, got {w[key]!r}")
    return x


def point(w: Mapping, key: str, what: str) -> np.ndarray:
    if key not in w:
        raise ValueError(f"{what}: missing key {key!r}")
    a = np.asarray(w[key], dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: {key!r} must be 3 finite numbers, got {w[key]!r}")
    return a


def direction(w: Mapping, key: str, what: str) -> np.ndarray:
    if key not in w:
        raise ValueError(f"{what}: missing key {key!r}")
    return _unit(w[key], f"{what}: {key!r}")


def size2(w: Mapping, what: str) -> tuple[float, float]:
    if "size" not in w:
        raise ValueError(f"{what}: missing key 'size'")
    s = np.asarray(w["size"], dtype=np.float64).reshape(-1)
    if s.shape != (2,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"{what}: 'size' must be two positive numbers [a, b], got {w['size']!r}")
    return float(s[0]), float(s[1])


def _unit(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: expected 3 finite numbers, got {v!r}")
    if float(np.linalg.norm(a)) < 1e-12:
        raise ValueError(f"{what}: zero-length vector")
    return unit(a)


# ------------------------------------------------------------------ frames and shapes
def basis(normal: np.ndarray, u_hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (u, v) spanning the plane with the given unit normal."""
    if u_hint is not None:
        u = u_hint - normal * float(np.dot(u_hint, normal))
        if np.linalg.norm(u) < 1e-9:
            raise ValueError("in-plane direction 'u' is parallel to the normal")
    else:
        helper = np.zeros(3)
        helper[int(np.argmin(np.abs(normal)))] = 1.0
        u = np.cross(normal, helper)
    u = u / np.linalg.norm(u)
    v = np.cross(normal, u)
    return u, v


def hinted_basis(normal: np.ndarray, u_hint: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """:func:`basis` along the wall's own ``u``, its error naming the wall."""
    try:
        return basis(normal, u_hint)
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None


def circle(center: np.ndarray, u: np.ndarray, v: np.ndarray, r: float, n: int = CIRCLE_SEGMENTS) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return center + r * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)


def rect_corners(center: np.ndarray, u: np.ndarray, v: np.ndarray, a: float, b: float) -> np.ndarray:
    ha, hb = 0.5 * a, 0.5 * b
    return np.array([center - ha * u - hb * v, center + ha * u - hb * v,
                     center + ha * u + hb * v, center - ha * u + hb * v])


def closed(p: np.ndarray) -> np.ndarray:
    return np.vstack([p, p[:1]]).astype(np.float32)


def quad(corners: np.ndarray, normal: np.ndarray) -> list:
    """A flat quadrilateral (its four corners in order): its surface and, as ``edges``, its outline."""
    return [("", WallMesh(corners, QUAD, normal)), ("edges", WallLines([closed(corners)]))]


def frustum(p: np.ndarray, ax: np.ndarray, r0: float, r1: float, h: float) -> list[np.ndarray]:
    """The rims (those of radius > 0) and GENERATORS generators of a cylinder or cone."""
    u, v = basis(ax)
    top = p + h * ax
    strips: list[np.ndarray] = []
    if r0 > 0:
        strips.append(circle(p, u, v, r0))
    if r1 > 0:
        strips.append(circle(top, u, v, r1))
    t = np.linspace(0.0, 2.0 * np.pi, GENERATORS, endpoint=False)
    d = np.cos(t)[:, None] * u + np.sin(t)[:, None] * v
    for i in range(GENERATORS):
        strips.append(np.array([p + r0 * d[i], top + r1 * d[i]]))
    return strips
