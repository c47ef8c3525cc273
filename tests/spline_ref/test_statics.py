"""Equilibrium shapes of the spline solver: convergence orders, agreement with the reference
solver, identities of the multipliers, branch checks and bad input."""
import numpy as np
import pytest

from spline_ref.statics import equilibrium


def orders(values, exact=None):
    """Observed orders from a sequence at element counts doubling each time."""
    v = np.asarray(values, dtype=float)
    if exact is None:  # differences of successive values
        d = np.abs(np.diff(v))
    else:
        d = np.abs(v - exact)
    return np.log2(d[:-1] / d[1:]), d


@pytest.mark.parametrize("c0", [0.0, 0.7])
@pytest.mark.parametrize("degree,ladder,min_order", [
    (3, (8, 16, 32), 3.8),     # measured 3.84, 4.00
    (4, (4, 8, 16), 7.0),      # measured 7.2, 8.0 (the sphere superconverges: 2(p-1) = 6)
    (5, (4, 8, 16), 7.5),      # measured 7.6, 8.1
])
def test_sphere_converges_at_measured_order(degree, ladder, min_order, c0):
    exact = (1 - c0 / 2) ** 2
    es = [equilibrium(1.0, c0, "prolate", elements=n, degree=degree) for n in ladder]
    assert all(r.converged and r.detected_branch == "sphere" for r in es)
    p, err = orders([r.energy for r in es], exact)
    assert np.all(p > min_order), (p, err)
    # tension from the area multiplier alone at v = 1: sigma = c0 (1 - c0/2)
    assert abs(es[-1].tension - c0 * (1 - c0 / 2)) < 1e-6


CASES = [("prolate", 0.8, 0.0), ("oblate", 0.7, 0.0), ("prolate", 0.8, 1.0),
         ("oblate", 0.8, -1.0)]


@pytest.mark.parametrize("branch,v,c0", CASES)
def test_shapes_converge_and_agree_with_reference(branch, v, c0):
    """Degree 4: e converges at order ~2(p-1) = 6 or better (measured 6.0-7.3), and at 64
    elements agrees with the independent reference solver to 1e-8 (measured 5e-11 to 4e-10)."""
    from verification.reference import equilibrium as reference

    res = [equilibrium(v, c0, branch, elements=n, degree=4) for n in (16, 32, 64)]
    assert all(r.converged and r.detected_branch == branch for r in res)
    ref = reference(v, c0, branch).to_dict()
    assert ref["converged"]
    p, err = orders([r.energy for r in res], ref["energy"])
    assert np.all(p > 5.5), (p, err)
    assert err[-1] < 1e-8
    assert abs(res[-1].tension - ref["tension"]) < 1e-6 * abs(ref["tension"])
    assert abs(res[-1].pressure - ref["pressure"]) < 1e-6 * abs(ref["pressure"])


def test_multiplier_identities():
    """p = 2 sigma / v at c0 = 0, and de/dv = p/6 at fixed area (central difference in v)."""
    r = equilibrium(0.8, 0.0, "prolate", elements=48, degree=5)
    assert abs(r.pressure - 2 * r.tension / r.reduced_volume) < 1e-8 * abs(r.pressure)
    for c0 in (0.0, 1.0):
        h = 1e-3
        ep = equilibrium(0.8 + h, c0, "prolate", elements=48, degree=5).energy
        em = equilibrium(0.8 - h, c0, "prolate", elements=48, degree=5).energy
        p = equilibrium(0.8, c0, "prolate", elements=48, degree=5).pressure
        # the O(h^2) error of the difference is ~1e-7 here
        assert abs((ep - em) / (2 * h) - p / 6) < 1e-6 * abs(p)


def test_penalty_bias_is_negligible():
    """The parametrisation penalty changes e by far less than the discretisation error."""
    e = [equilibrium(0.8, 0.0, "prolate", elements=32, degree=4, penalty=k).energy
         for k in (3e-3, 1e-2, 3e-2)]
    assert max(e) - min(e) < 2e-10  # measured 1.1e-10 (discretisation error there: 3e-10)


def test_augmented_lagrangian_agrees_with_newton():
    a = equilibrium(0.85, 0.0, "prolate", elements=24, degree=4, method="augmented-lagrangian")
    b = equilibrium(0.85, 0.0, "prolate", elements=24, degree=4)
    assert a.converged and b.converged
    assert abs(a.energy - b.energy) < 1e-9
    assert abs(a.tension - b.tension) < 1e-5 * abs(b.tension)


def test_stomatocyte_branch():
    """At v = 0.55 the stomatocyte exists, is stable, lies below the oblate (SBL 1991), and
    approaches the reference value as the mesh is refined."""
    from verification.reference import equilibrium as reference

    sto = equilibrium(0.55, 0.0, "stomatocyte", elements=32, degree=5)
    obl = equilibrium(0.55, 0.0, "oblate", elements=32, degree=5)
    assert sto.converged and sto.detected_branch == "stomatocyte"
    assert obl.converged and obl.detected_branch == "oblate"
    assert sto.energy < obl.energy
    assert sto.min_reduced_eigenvalue > 0  # stable
    ref = reference(0.55, 0.0, "stomatocyte").to_dict()["energy"]
    assert 0 < sto.energy - ref < 1e-5  # measured 5.5e-6 at 32 elements


def test_penalty_polish_removes_the_parametrisation_bias_of_a_narrow_neck():
    """The stomatocyte at v = 0.55, c0 = 0.2 on 24 quintic spans: with the default penalty e is
    1.19e-3 above the reference solver's (the penalty fixes a parametrisation that cannot
    resolve the neck), polished down to the weight 1e-6 it is 3.45e-7 above (measured); the
    polished shape is still a stable stomatocyte."""
    from verification.reference import equilibrium as reference

    ref = reference(0.55, 0.2, "stomatocyte").to_dict()["energy"]
    raw = equilibrium(0.55, 0.2, "stomatocyte", elements=24, degree=5)
    pol = equilibrium(0.55, 0.2, "stomatocyte", elements=24, degree=5, polish=True)
    assert raw.converged and pol.converged and pol.detected_branch == "stomatocyte"
    assert raw.penalty == pytest.approx(1e-2) and pol.penalty == pytest.approx(1e-6)
    assert 1e-3 < raw.energy / ref - 1 < 1.5e-3
    assert 0 < pol.energy / ref - 1 < 1e-6
    assert pol.min_reduced_eigenvalue > 0


@pytest.mark.slow
@pytest.mark.parametrize("degree,min_order", [(4, 7.0), (5, 10.0)])
def test_stomatocyte_converges_and_agrees_at_64(degree, min_order):
    """Graded parametrisation: measured orders 9.5, 7.6 (degree 4) and 11.3, 11.7 (degree 5)
    on 32, 48, 64 elements; at 64 elements |de| = 6e-8 (degree 4) and 2e-9 (degree 5)."""
    from verification.reference import equilibrium as reference

    ref = reference(0.55, 0.0, "stomatocyte").to_dict()["energy"]
    ns = (32, 48, 64)
    err = np.array([equilibrium(0.55, 0.0, "stomatocyte", elements=n, degree=degree).energy - ref
                    for n in ns])
    p = np.log(np.abs(err[:-1] / err[1:])) / np.log(np.array(ns[1:]) / np.array(ns[:-1]))
    assert np.all(p > min_order), (p, err)
    if degree == 5:
        assert abs(err[-1]) < 1e-8


def test_pear_branch_matches_reference():
    """The unstable pear at (v, c0) = (0.8, 3): |de| measured 1.3e-6 (24 elements), 4.3e-8 (32),
    4.9e-10 (48), 3.2e-11 (64); one negative reduced eigenvalue, as the reference finds."""
    from verification.reference import equilibrium as reference

    ref = reference(0.8, 3.0, "pear").to_dict()
    r = equilibrium(0.8, 3.0, "pear", elements=32, degree=5)
    assert r.converged and r.detected_branch == "pear"
    assert abs(r.energy - ref["energy"]) < 1e-7
    assert abs(r.tension - ref["tension"]) < 1e-4 * abs(ref["tension"])
    assert r.min_reduced_eigenvalue < 0


@pytest.mark.parametrize("branch,v,c0,tol", [
    # 48 elements, degree 5; measured |de|: 6.8e-10, 2.5e-7, 4.1e-11, 2.0e-7, 2.3e-8, 1.4e-11
    ("prolate", 0.5, 0.0, 5e-9),
    ("prolate", 0.4, 0.0, 1e-6),
    ("oblate", 0.52, 0.0, 1e-9),
    ("stomatocyte", 0.5, 0.0, 1e-6),
    ("stomatocyte", 0.65, 0.0, 1e-7),
    ("oblate", 0.7, 1.0, 1e-9),
])
def test_branches_across_volumes(branch, v, c0, tol):
    """Continuation reaches the branch away from the canonical points too."""
    from verification.reference import equilibrium as reference

    r = equilibrium(v, c0, branch, elements=48, degree=5)
    assert r.converged and r.detected_branch == branch
    assert abs(r.energy - reference(v, c0, branch).to_dict()["energy"]) < tol


def test_branch_ends_are_input_errors():
    with pytest.raises(ValueError, match="fold"):
        equilibrium(0.7, 0.0, "stomatocyte")
    with pytest.raises(ValueError, match="poles"):
        equilibrium(0.45, 0.0, "oblate")


def test_sampling_and_pole_regularity():
    r = equilibrium(0.8, 0.0, "prolate", elements=16, degree=4)
    R, Z = r.sample(np.array([0.0, 0.5, 1.0]))
    assert R[0] == 0.0 and R[2] == 0.0 and R[1] > 0
    P = r.P.reshape(2, -1)
    assert P[1, 0] == P[1, 1] and P[1, -1] == P[1, -2]


@pytest.mark.parametrize("kwargs,match", [
    (dict(reduced_volume=0.0), "reduced volume"),
    (dict(reduced_volume=1.2), "reduced volume"),
    (dict(reduced_volume=0.8, degree=2), "degree"),
    (dict(reduced_volume=0.8, elements=2), "elements"),
    (dict(reduced_volume=0.8, branch="banana"), "unknown branch"),
    (dict(reduced_volume=1.0, branch="stomatocyte"), "does not exist"),
    (dict(reduced_volume=0.9, branch="pear", c0=0.0), "c0"),
])
def test_impossible_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        equilibrium(**kwargs)


@pytest.mark.slow
@pytest.mark.parametrize("degree, gap", [(3, 1e-6), (5, 1e-10)])
def test_stomatocyte_at_128_spans_converges(degree, gap):
    """At 128 spans the KKT polish reaches its round-off floor (1.9e-10 against tol 1e-10 at
    degree 3) and used to wander there to the iteration limit: the stomatocyte came back as
    failed and ungraded (degree 3: e 2.4e-5 above the reference, degree 5: a wrong shape, e
    1.218). With the stagnation rule of kkt_newton, measured: e - e_ref = 4.2e-7 (degree 3;
    4.7e-6 at 96) and 3.0e-12 (degree 5), about 110 s each; since the rule is applied as soon
    as it holds (not only at the iteration limit), 4.2e-7 and 3.4e-12 in about 8 s each."""
    from verification.reference import equilibrium as reference

    r = equilibrium(0.55, 0.0, "stomatocyte", 128, degree)
    assert r.converged, r.message
    assert 0.0 < r.energy - reference(0.55, 0.0, "stomatocyte").energy < gap
