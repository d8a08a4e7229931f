"""The one internal parameter and regressor layout (chapter 3, see docs/conventions.md).

theta = [a1..an, b1..bm]; h(k-1) = [y(k-1)..y(k-n), u(k-1)..u(k-m)];
z(k-1) = h(k-1) without u(k-1); C = theta without b1. All helpers take a
leading batch axis.
"""

from __future__ import annotations

import numpy as np


def b1_index(n: int) -> int:
    """Position of b1 (and of u(k-1) in h) in the internal layout."""
    return n


def split_theta(theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(b1, C)`` of (3.12): ``b1 = theta[..., n]``, ``C`` the rest."""
    theta = np.asarray(theta, dtype=float)
    return theta[..., n], np.delete(theta, n, axis=-1)


def z_from_h(h: np.ndarray, n: int) -> np.ndarray:
    """z(k-1): h(k-1) without u(k-1)."""
    return np.delete(np.asarray(h, dtype=float), n, axis=-1)


def h_from_z(z: np.ndarray, u: np.ndarray, n: int) -> np.ndarray:
    """h(k-1) = z(k-1) with u(k-1) inserted at position n."""
    z = np.asarray(z, dtype=float)
    u = np.asarray(u, dtype=float)
    return np.concatenate([z[..., :n], u[..., None], z[..., n:]], axis=-1)


def build_z(y_hist: np.ndarray, u_hist: np.ndarray, n: int, m: int) -> np.ndarray:
    """z(k-1) from histories (most recent first: y_hist[:,0]=y(k-1), u_hist[:,0]=u(k-2))."""
    return np.concatenate([y_hist[:, :n], u_hist[:, : m - 1]], axis=-1)


def theta_from_ab(a, b) -> np.ndarray:
    """Stack ``[a1..an, b1..bm]``."""
    return np.concatenate([np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))])
