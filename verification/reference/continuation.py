"""Pseudo-arclength continuation of equilibrium branches in (x, lam, v) at fixed c0.

The KKT system F(x, lam; v) = 0 of ``statics`` is augmented by the arclength condition
tau . (X - X_prev) = ds, X = (x, v) (multipliers excluded from the metric), so branches are
followed through folds in v. The tangent tau solves [dF/dX; tau_prev] tau = (0, 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from verification.reference.functionals import evaluate
from verification.reference.statics import FOUR_PI, _kkt, _weights


@dataclass
class Point:
    v: float
    x: np.ndarray
    lam: np.ndarray


def _system(disc, x, lam, v, c0, closure):
    f, g, h = evaluate(disc, x, c0, weights=_weights(lam, closure))
    res, K = _kkt(f, g, h, lam, v, closure)
    n = x.size
    dFdv = np.zeros(res.size)
    dFdv[n + 1] = -FOUR_PI / 3.0          # d(V - 4 pi v / 3)/dv
    return res, K, dFdv


def _pack(x, lam, v, k):
    return np.r_[x, lam[:k], v]


def _unpack(X, n, k):
    lam = np.zeros(3)
    lam[:k] = X[n:n + k]
    return X[:n], lam, X[-1]


def _metric(n, k):
    """Weights of the arclength metric: x and v count, multipliers do not."""
    w = np.ones(n + k + 1)
    w[n:n + k] = 0.0
    return w


def tangent(disc, p: Point, c0, closure, prev=None, sign=1.0):
    """Unit tangent (in the metric) at p; oriented along prev or with sign of dv."""
    k = 3 if closure else 2
    n = p.x.size
    res, K, dFdv = _system(disc, p.x, p.lam, p.v, c0, closure)
    J = np.hstack([K, dFdv[:, None]])
    w = _metric(n, k)
    if prev is None:
        # dX/dv from K dX = -dF/dv with dv = 1
        t = np.r_[np.linalg.solve(K, -dFdv), 1.0]
        t *= sign
    else:
        A = np.vstack([J, w * prev])
        rhs = np.zeros(A.shape[0])
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
    return t / math.sqrt(np.sum(w * t * t))


def corrector(disc, Xp, tau, c0, closure, n, tol=1e-11, maxiter=15):
    """Newton on F = 0, w tau . (X - Xp) = 0 from the predictor Xp."""
    k = 3 if closure else 2
    w = _metric(n, k)
    X = Xp.copy()
    for it in range(maxiter):
        x, lam, v = _unpack(X, n, k)
        res, K, dFdv = _system(disc, x, lam, v, c0, closure)
        arc = float(np.sum(w * tau * (X - Xp)))
        R = np.r_[res, arc]
        if not np.all(np.isfinite(R)):
            return None
        if np.max(np.abs(R)) < tol:
            return Point(v, x, lam)
        A = np.vstack([np.hstack([K, dFdv[:, None]]), w * tau])
        try:
            X = X - np.linalg.solve(A, R)
        except np.linalg.LinAlgError:
            return None
        if not np.all(disc.Q @ np.cos(np.pi * disc.t + disc.B @ X[:n - 1]) > 0):
            return None
    return None


def follow(disc, start: Point, c0, closure, ds=0.02, sign=-1.0, max_steps=400,
           stop=None, ds_min=1e-5, ds_max=0.05, direction=None):
    """Follow a branch from ``start`` with initial dv of sign ``sign``, or along ``direction``
    (an x-space vector: branch switching at a bifurcation, e.g. the critical eigenvector).

    stop(point) -> str or None ends the run with that reason. Returns (points, reason).
    """
    n = start.x.size
    k = 3 if closure else 2
    pts = [start]
    if direction is None:
        tau = tangent(disc, start, c0, closure, sign=sign)
    else:
        tau = np.zeros(n + k + 1)
        tau[:n] = direction / np.linalg.norm(direction)
    reason = "max_steps"
    for _ in range(max_steps):
        p = pts[-1]
        X0 = _pack(p.x, p.lam, p.v, k)
        while True:
            q = corrector(disc, X0 + ds * tau, tau, c0, closure, n)
            if q is not None:
                # reject if the step turned back sharply (branch jumping)
                Xq = _pack(q.x, q.lam, q.v, k)
                step = Xq - X0
                if np.sum(_metric(n, k) * step * tau) > 0.5 * ds:
                    break
            ds *= 0.5
            if ds < ds_min:
                return pts, "step size underflow"
        pts.append(q)
        tau = tangent(disc, q, c0, closure, prev=tau)
        ds = min(ds_max, ds * 1.3)
        if stop is not None:
            r = stop(q)
            if r:
                reason = r
                break
    return pts, reason


def solve_at_pressure(disc, guess: Point, p, c0, closure, tol=1e-11, maxiter=30):
    """KKT point with the pressure fixed at p and v free (regular at folds in v)."""
    n = guess.x.size
    k = 3 if closure else 2
    X = _pack(guess.x, guess.lam, guess.v, k)
    X[n + 1] = p
    for it in range(maxiter):
        x, lam, v = _unpack(X, n, k)
        res, K, dFdv = _system(disc, x, lam, v, c0, closure)
        A = np.hstack([K, dFdv[:, None]])
        row = np.zeros(n + k + 1)
        row[n + 1] = 1.0
        A = np.vstack([A, row])
        R = np.r_[res, X[n + 1] - p]
        if np.max(np.abs(R)) < tol:
            return Point(v, x, lam)
        X = X - np.linalg.solve(A, R)
    return None
