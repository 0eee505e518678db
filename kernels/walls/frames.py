"""The unit vectors a gap builder derives on the host, once per wall, and where a moving wall is at a
time, for its drawing (NumPy only)."""
import math

import numpy as np


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def perpendicular_basis(n):
    """Two unit vectors completing n to an orthonormal basis."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = unit(np.cross(n, a))
    return u, np.cross(n, u)


def in_plane_frame(g, n):
    """A rectangle's in-plane unit vectors (``u`` made orthogonal to the unit normal n, v = n × u) and
    its half sides (``size``): a rectangle wall's or a rectangular orifice's."""
    u = np.asarray(g["u"], float)
    u = unit(u - u.dot(n) * n)
    v = np.cross(n, u)
    return u, v, 0.5 * g["size"][0], 0.5 * g["size"][1]


def rotation(rotation_vector) -> np.ndarray:
    """The 3 × 3 rotation by |φ| about φ (Rodrigues' rotation formula)."""
    phi = np.asarray(rotation_vector, float)
    angle = float(np.linalg.norm(phi))
    if angle == 0.0:
        return np.eye(3)
    k = phi / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


def moves(w) -> bool:
    """A wall dict that moves: a velocity, or an angular velocity (a mesh)."""
    return any(np.any(np.asarray(w.get(key) or 0.0, float)) for key in ("velocity", "angular_velocity"))


def pose(w, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, shift): the point X of wall dict ``w`` at t = 0 is at R X + shift at time t. The wall moves
    with its ``velocity`` and turns at its ``angular_velocity`` about its ``center`` (a mesh's keys),
    which moves with it: X → c + v t + R(ω t) (X − c)."""
    v = np.asarray(w.get("velocity") or (0.0, 0.0, 0.0), float)
    c = np.asarray(w.get("center") or (0.0, 0.0, 0.0), float)
    turn = rotation(np.asarray(w.get("angular_velocity") or (0.0, 0.0, 0.0), float) * t)
    return turn, c + v * t - turn @ c
