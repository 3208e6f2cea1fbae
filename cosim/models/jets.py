"""Truncated derivative jets: a quantity and its first K-1 time derivatives, vectorised.

A scalar jet is an array of shape ``(K, *shape)`` (index = derivative order), a 3-vector jet
``(K, 3, *shape)``. Products follow the Leibniz rule ``(fg)⁽ⁿ⁾ = Σ C(n,k) f⁽ᵏ⁾ g⁽ⁿ⁻ᵏ⁾``, so
every result is exact (no finite differences): the flatness map of :mod:`cosim.models.flatness`
is built from these operations.
"""

from __future__ import annotations

from math import comb

import numpy as np


def order(a: np.ndarray) -> int:
    return a.shape[0]


def truncate(a: np.ndarray, k: int) -> np.ndarray:
    return a[:k]


def derivative(a: np.ndarray) -> np.ndarray:
    """The jet of the time derivative (one order shorter)."""
    return a[1:]


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of two jets (scalar·scalar, scalar·vector with the scalar of shape (K, N) and
    the vector (K, 3, N), or elementwise for equal shapes)."""
    k = min(a.shape[0], b.shape[0])
    if a.ndim < b.ndim:
        a = a[:, None]
    elif b.ndim < a.ndim:
        b = b[:, None]
    out = np.zeros((k,) + np.broadcast_shapes(a.shape[1:], b.shape[1:]))
    for n in range(k):
        for j in range(n + 1):
            out[n] += comb(n, j) * a[j] * b[n - j]
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product of two vector jets (K, 3, ...) -> scalar jet (K, ...)."""
    k = min(a.shape[0], b.shape[0])
    out = np.zeros((k,) + np.broadcast_shapes(a.shape[2:], b.shape[2:]))
    for n in range(k):
        for j in range(n + 1):
            out[n] += comb(n, j) * np.einsum("i...,i...->...", a[j], b[n - j])
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two vector jets."""
    k = min(a.shape[0], b.shape[0])
    out = np.zeros((k, 3) + np.broadcast_shapes(a.shape[2:], b.shape[2:]))
    for n in range(k):
        for j in range(n + 1):
            out[n] += comb(n, j) * np.cross(a[j], b[n - j], axis=0)
    return out


def reciprocal(g: np.ndarray) -> np.ndarray:
    """Jet of 1/g."""
    k = g.shape[0]
    r = np.zeros_like(g, dtype=float)
    r[0] = 1.0 / g[0]
    for n in range(1, k):
        acc = np.zeros_like(g[0], dtype=float)
        for j in range(1, n + 1):
            acc += comb(n, j) * g[j] * r[n - j]
        r[n] = -acc * r[0]
    return r


def sqrt(f: np.ndarray) -> np.ndarray:
    """Jet of √f (f⁽⁰⁾ > 0)."""
    k = f.shape[0]
    s = np.zeros_like(f, dtype=float)
    s[0] = np.sqrt(f[0])
    for n in range(1, k):
        acc = f[n].astype(float).copy()
        for j in range(1, n):
            acc -= comb(n, j) * s[j] * s[n - j]
        s[n] = acc / (2.0 * s[0])
    return s


def sin_cos(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jets of sin u and cos u (from s' = c u', c' = -s u')."""
    k = u.shape[0]
    s = np.zeros_like(u, dtype=float)
    c = np.zeros_like(u, dtype=float)
    s[0] = np.sin(u[0])
    c[0] = np.cos(u[0])
    for n in range(1, k):
        for j in range(n):
            w = comb(n - 1, j) * u[n - j]
            s[n] += w * c[j]
            c[n] -= w * s[j]
    return s, c


def normalize(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jets of the unit vector v/|v| and of the norm |v|."""
    norm = sqrt(dot(v, v))
    return mul(reciprocal(norm), v), norm
