"""Reference spectral solver: derivatives, exact sphere, canonical cases, convergence, identities."""
import math
import time

import numpy as np
import pytest

from verification.cases import STATIC_CASES
from verification.reference import equilibrium
from verification.reference import statics
from verification.reference.functionals import evaluate
from verification.reference.geometry import discretisation


def _random_x(m, seed=0):
    rng = np.random.default_rng(seed)
    return np.r_[0.1 * rng.standard_normal(m) / np.arange(1, m + 1) ** 2, 3.3]


@pytest.mark.parametrize("c0", [0.0, 1.7, -2.0])
def test_gradient_and_hessian_against_complex_step(c0):
    m = 14
    disc = discretisation(tuple(range(1, m + 1)), 60)
    x = _random_x(m)
    f, g, h = evaluate(disc, x, c0)
    hw = evaluate(disc, x, c0, weights=[1.0, 0.3, -2.0, 0.7])[2]
    step = 1e-30
    for j in range(x.size):
        xc = x.astype(complex)
        xc[j] += 1j * step
        fc, gc, _ = evaluate(disc, xc, c0, order=1)
        assert np.allclose(fc.imag / step, g[:, j], rtol=1e-12, atol=1e-12)
        assert np.allclose(gc.imag / step, h[:, :, j], rtol=1e-11, atol=1e-11)
    assert np.allclose(hw, h[0] + 0.3 * h[1] - 2.0 * h[2] + 0.7 * h[3], atol=1e-12)


def test_scale_invariance():
    """At c0 = 0 E does not depend on L; S ~ L^2, V ~ L^3."""
    m = 14
    disc = discretisation(tuple(range(1, m + 1)), 60)
    x = _random_x(m, seed=3)
    f = evaluate(disc, x, 0.0, order=0)[0]
    y = x.copy()
    y[-1] *= 1.7
    fy = evaluate(disc, y, 0.0, order=0)[0]
    assert fy[0] == pytest.approx(f[0], rel=1e-14)
    assert fy[1] == pytest.approx(1.7**2 * f[1], rel=1e-14)
    assert fy[2] == pytest.approx(1.7**3 * f[2], rel=1e-14)


def test_mirror_invariance():
    """The mirror image of a closed shape (psi(t) -> pi - psi(1 - t): odd modes flip sign) has
    the same E, S, V and is again a KKT point with the same tension and pressure."""
    r = equilibrium(0.55, 0.0, "stomatocyte", elements=64)
    disc = discretisation(r.modes, r.quadrature_nodes)
    mirror = r.x.copy()
    mirror[:-1] *= (-1.0) ** np.arange(1, len(r.modes) + 1)
    a = evaluate(disc, r.x, 0.0, order=0)[0]
    b = evaluate(disc, mirror, 0.0, order=0)[0]
    assert np.allclose(a[:3], b[:3], rtol=1e-12)
    # E, S, V are mirror-invariant only on closed curves, so the closure multiplier changes;
    # the physical multipliers sigma and p must not
    lam = statics.multipliers_guess(disc, mirror, 0.0)
    res = statics.kkt_residual(disc, mirror, lam, 0.55, 0.0)
    assert np.max(np.abs(res)) < 1e-10
    assert lam[0] == pytest.approx(r.tension, rel=1e-9)
    assert lam[1] == pytest.approx(r.pressure, rel=1e-9)


@pytest.mark.parametrize("c0", [-2.0, 0.0, 0.7, 3.0])
def test_sphere_exact(c0):
    r = equilibrium(1.0, c0, "prolate")
    assert r.converged
    assert r.energy == pytest.approx((2.0 - c0) ** 2 / 4.0, rel=1e-13, abs=1e-14)
    assert r.area == pytest.approx(4 * math.pi, rel=1e-14)
    assert r.volume == pytest.approx(4 * math.pi / 3, rel=1e-14)
    assert r.pressure == 0.0
    assert r.tension == pytest.approx(c0 * (1 - c0 / 2), abs=1e-15)
    assert r.kkt_residual < 1e-11
    rr, zz = r.sample(np.linspace(0, 1, 101))
    assert np.allclose(rr**2 + (zz - 1.0) ** 2, 1.0, atol=1e-13)


@pytest.mark.parametrize("branch", ["prolate", "oblate"])
@pytest.mark.parametrize("v", [0.9999, 1 - 1e-7])
def test_near_sphere(branch, v):
    """Between the seed volume and v = 1 the branches are seeded directly; e -> 1 linearly."""
    r = equilibrium(v, 0.0, branch)
    assert r.converged and r.resolved
    assert 0.0 < r.energy - 1.0 < 3.0 * (1.0 - v)
    assert abs(r.pressure - 2.0 * r.tension / v) < 1e-9


@pytest.mark.parametrize("branch,v,c0", STATIC_CASES)
def test_canonical_cases(branch, v, c0):
    """Every canonical case converges on its branch, fast, and to 1e-11 in e (self-convergence:
    default against default + 32 modes)."""
    statics._solve.cache_clear()
    statics._PATHS.clear()
    t0 = time.perf_counter()
    r = equilibrium(v, c0, branch)
    elapsed = time.perf_counter() - t0
    assert r.converged, r.message
    assert elapsed < 10.0
    assert statics.is_branch(branch, statics.classify(r.modes, r.x))
    assert r.area == pytest.approx(4 * math.pi, rel=1e-13)
    assert r.volume == pytest.approx(4 * math.pi * v / 3, rel=1e-13)
    finer = equilibrium(v, c0, branch, elements=r.elements + 32)
    assert finer.converged
    assert abs(finer.energy - r.energy) < 1e-11
    assert abs(finer.pressure - r.pressure) < 1e-8 * max(1.0, abs(r.pressure))
    d = r.to_dict()
    assert d["solver"] == "reference" and d["degree"] is None and d["elements"] == r.elements
    rr, zz = r.sample(np.array([0.0, 1.0]))
    assert np.allclose(rr, 0.0, atol=1e-13)


PEAR = ("pear", 0.8, 3.0)


def test_pear_case():
    """The pear of (v, c0) = (0.8, 3): on the branch born where the prolate loses up-down
    stability (subcritical there, so this pear is a saddle: one negative eigenvalue)."""
    branch, v, c0 = PEAR
    r = equilibrium(v, c0, branch)
    assert r.converged, r.message
    assert statics.is_branch("pear", statics.classify(r.modes, r.x))
    finer = equilibrium(v, c0, branch, elements=r.elements + 32)
    assert abs(finer.energy - r.energy) < 1e-11
    assert r.unstable_modes == 1
    vb, _ = statics.prolate_pear_bifurcation(c0)
    assert vb < v
    assert abs(_dedv(branch, v, c0) - r.pressure / 6.0) < 1e-9


@pytest.mark.parametrize("branch,vs", [
    ("prolate", (0.55, 0.7, 0.95)), ("oblate", (0.55, 0.7, 0.95)),
    ("stomatocyte", (0.6, 0.66)),
])
def test_first_solve_time_at_c0_zero(branch, vs):
    """Any solve at c0 = 0, v >= 0.55 takes < 10 s from empty caches (measured: < 1 s)."""
    for v in vs:
        statics._solve.cache_clear()
        statics._PATHS.clear()
        t0 = time.perf_counter()
        r = equilibrium(v, 0.0, branch)
        assert time.perf_counter() - t0 < 10.0
        assert r.converged


def _convergence(branch, v, c0, ns, n_ref):
    ref = equilibrium(v, c0, branch, elements=n_ref).energy
    return np.array([abs(equilibrium(v, c0, branch, elements=n).energy - ref) for n in ns])


@pytest.mark.parametrize("branch,v,ns,n_ref", [
    ("prolate", 0.65, [8, 10, 12, 14, 16, 18, 20], 64),
    ("oblate", 0.55, [8, 10, 12, 14], 64),
    ("stomatocyte", 0.55, [64, 96, 128, 160, 192], 256),
])
def test_exponential_convergence(branch, v, ns, n_ref):
    """Errors fall by > 1e3 with an effective algebraic order > 10 over the range, and the
    exponential fit log(err) ~ a + b N predicts < 1e-11 at the default resolution."""
    err = _convergence(branch, v, 0.0, ns, n_ref)
    keep = err > 1e-13
    ns, err = np.asarray(ns)[keep], err[keep]
    assert len(ns) >= 3
    assert err[-1] < 1e-3 * err[0]
    order = -math.log(err[-1] / err[0]) / math.log(ns[-1] / ns[0])
    assert order > 10
    rate, icpt = np.polyfit(ns, np.log(err), 1)
    assert rate < 0
    assert math.exp(icpt + rate * statics.DEFAULT_MODES[branch]) < 1e-11


def _dedv(branch, v, c0, h=5e-4):
    e = [equilibrium(v + k * h, c0, branch).energy for k in (-2, -1, 1, 2)]
    return (e[0] - 8 * e[1] + 8 * e[2] - e[3]) / (12 * h)


@pytest.mark.parametrize("branch,v,c0", STATIC_CASES)
def test_identities(branch, v, c0):
    """de/dv = p/6 at fixed area (4th-order differences, h = 5e-4: truncation ~5e-11 measured
    from its h^4 decay); p = 2 sigma / v at c0 = 0."""
    r = equilibrium(v, c0, branch)
    assert abs(_dedv(branch, v, c0) - r.pressure / 6.0) < 1e-9
    if c0 == 0.0:
        assert abs(r.pressure - 2.0 * r.tension / v) < 1e-9


def test_stability_eigenvalues_converge():
    """Reduced-Hessian eigenvalues (normal-displacement metric) converge with the modes like e;
    the Euclidean coefficient metric gives the same inertia."""
    a = equilibrium(0.8, 0.0, "prolate")
    b = equilibrium(0.8, 0.0, "prolate", elements=a.elements + 16)
    assert np.allclose(a.stability_eigenvalues, b.stability_eigenvalues, rtol=1e-9)
    assert a.unstable_modes == b.unstable_modes == 0
    s = equilibrium(0.55, 0.0, "stomatocyte")
    t = equilibrium(0.55, 0.0, "stomatocyte", elements=s.elements + 32)
    assert np.allclose(s.stability_eigenvalues[:3], t.stability_eigenvalues[:3], rtol=1e-7)
    p = equilibrium(0.8, 3.0, "pear")
    disc = discretisation(p.modes, p.quadrature_nodes)
    lam = np.array([p.tension, p.pressure, p.closure_multiplier])
    e1 = statics.reduced_hessian(disc, p.x, lam, 3.0, count=4)[0]
    e2 = statics.reduced_hessian(disc, p.x, lam, 3.0, count=4, metric="coefficients")[0]
    assert np.array_equal(e1 < 0, e2 < 0) and (e1 < 0).sum() == 1


def test_resolution_flag():
    """Explicit too-few modes: solved but flagged unresolved; default: modes raised until
    resolved (the stomatocyte's neck narrows as v decreases)."""
    r = equilibrium(0.55, 0.0, "stomatocyte", elements=64)
    assert r.converged and not r.resolved
    d = equilibrium(0.4, 0.0, "stomatocyte")
    assert d.converged and d.resolved and d.elements > statics.DEFAULT_MODES["stomatocyte"]
    assert abs(d.energy - equilibrium(0.4, 0.0, "stomatocyte", elements=d.elements + 48).energy) < 1e-10


@pytest.mark.parametrize("kwargs", [
    dict(reduced_volume=0.0), dict(reduced_volume=1.2), dict(reduced_volume=0.8, branch="torus"),
    dict(reduced_volume=0.8, elements=3), dict(reduced_volume=0.8, branch="pear", c0=0.0),
    dict(reduced_volume=1.0, branch="stomatocyte"),
])
def test_impossible_input(kwargs):
    with pytest.raises(ValueError):
        equilibrium(**kwargs)


def test_branch_that_ends_raises():
    """The oblate's poles meet near v = 0.503 at c0 = 0: below, no oblate exists."""
    with pytest.raises(ValueError):
        equilibrium(0.45, 0.0, "oblate")


def test_cli_json(capsys):
    import json

    from verification.cli import main

    assert main(["equilibrium", "--solver", "reference", "--branch", "oblate", "-v", "0.7",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["solver"] == "reference" and d["degree"] is None and d["converged"] is True
    assert d["energy"] == pytest.approx(equilibrium(0.7, 0.0, "oblate").energy, rel=1e-15)
    assert main(["equilibrium", "--solver", "reference", "-v", "0.8", "--elements", "2"]) == 2
