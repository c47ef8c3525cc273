"""Equilibrium shapes of the FEM solver: sphere orders, identities, branches, agreement with the
independent reference solver (verification.reference), interface and input checks."""
import json
import time

import numpy as np
import pytest

from membrane_fem import statics
from membrane_fem.statics import classify, equilibrium, shape_metrics
from verification.cases import STATIC_CASES


def _reference(branch, v, c0):
    from verification.reference import equilibrium as ref_equilibrium  # may be absent at first

    r = ref_equilibrium(v, c0, branch)
    assert r.to_dict()["converged"]
    return r.to_dict()


@pytest.fixture(scope="module")
def references():
    return {case: _reference(*case) for case in STATIC_CASES}


@pytest.fixture(scope="module")
def fem64():
    # the pear with the default number of elements (64): the default call must find it
    return {case: equilibrium(case[1], case[2], case[0], elements=None if case[0] == "pear" else 64)
            for case in STATIC_CASES}


# --- the sphere (v = 1) ---------------------------------------------------------------------------

@pytest.mark.parametrize("c0", [0.0, 1.0, -1.0])
def test_sphere_converges_at_eighth_order_with_node_spacing(c0):
    """e -> (2 - c0)^2 / 4, measured order 8.0 (free tangent lengths: geometric Hermite
    interpolation of the circle); sigma -> c0 (1 - c0/2), p = 0 by convention at v = 1."""
    errs = []
    for n in (4, 8):
        r = equilibrium(1.0, c0, elements=n)
        assert r.converged and r.pressure == 0.0
        errs.append(abs(r.energy - (2.0 - c0) ** 2 / 4.0))
    assert errs[-1] < 1e-9
    assert np.log2(errs[0] / errs[1]) > 7.5
    assert abs(r.tension - c0 * (1.0 - c0 / 2.0)) < 1e-9


def test_sphere_converges_at_fourth_order_with_the_seed_functional():
    """With A = int (a')^2 dS the speed is nearly constant inside elements: e error ~ h^4
    (measured orders 3.8, 4.0)."""
    errs = [equilibrium(1.0, 0.0, elements=n, parametrisation="seed").energy - 1.0
            for n in (4, 8, 16)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.7) and errs[-1] > 0.0


# --- identities and invariances ----------------------------------------------------------------

def test_pressure_tension_identity_and_de_dv():
    """At c0 = 0: p = 2 sigma / v; at fixed area: de/dv = p/6 (central difference in v)."""
    v, dv, n = 0.8, 1e-3, 32
    r = equilibrium(v, 0.0, "prolate", elements=n)
    assert abs(r.pressure - 2.0 * r.tension / v) < 1e-7 * abs(r.pressure)
    ep = equilibrium(v + dv, 0.0, "prolate", elements=n).energy
    em = equilibrium(v - dv, 0.0, "prolate", elements=n).energy
    assert abs((ep - em) / (2 * dv) - r.pressure / 6.0) < 1e-5 * abs(r.pressure)


def test_result_does_not_depend_on_the_spacing_weight():
    """The node-spacing functional only places nodes: e moves by < 1e-11 between weights
    1 and 0.1 at 32 elements (measured 5e-12)."""
    a = equilibrium(0.8, 0.0, "prolate", elements=32, penalty=1.0)
    b = equilibrium(0.8, 0.0, "prolate", elements=32, penalty=0.1)
    assert a.converged and b.converged
    assert abs(a.energy - b.energy) < 1e-11


def test_default_quadrature_is_exact_to_rounding_on_an_equilibrium_shape():
    """Pole quadrature: re-evaluating the 64-element prolate with Gauss order 25 changes e by
    < 1e-13 (measured 4e-15; order 7 gives 2.5e-13, order 5 4e-10)."""
    from membrane_fem import functionals as fn
    from membrane_fem.geometry import HermiteCurve

    r = equilibrium(0.8, 0.0, "prolate", elements=64)
    fine = HermiteCurve(r.curve.nodes, intorder=25)
    assert abs(r.energy - fn.energy(fine, r.x) / (8 * np.pi)) < 1e-13


def test_shape_is_translated_to_the_pole_midpoint_and_symmetric():
    r = equilibrium(0.8, 0.0, "prolate", elements=32)
    rr, z = r.sample(np.array([0.0, 0.5, 1.0]))
    assert abs(z[0] + z[2]) < 1e-12 and rr[0] == 0.0 and rr[2] == 0.0
    assert abs(r.metrics["asymmetry"]) < 1e-10


# --- the canonical cases against the reference solver -------------------------------------------

@pytest.mark.parametrize("case", [c for c in STATIC_CASES if c[0] not in ("stomatocyte", "pear")])
def test_agrees_with_reference_at_64_elements(case, references, fem64):
    """|e - e_ref| <= 1e-8 (measured 1.6e-10 .. 5.1e-10); sigma and p to 5e-8 (measured <= 1e-8)."""
    r, ref = fem64[case], references[case]
    assert r.converged and r.branch_detected == case[0]
    assert abs(r.energy - ref["energy"]) < 1e-8
    assert abs(r.tension - ref["tension"]) < 5e-8
    assert abs(r.pressure - ref["pressure"]) < 5e-8
    assert abs(r.area - 4 * np.pi) < 1e-10 and abs(r.volume - case[1] * 4 * np.pi / 3) < 1e-10


def test_stomatocyte_against_reference_at_64_elements(references, fem64):
    """The narrow neck (r = 0.096) is resolved by two passes of curvature-jump mesh adaptation:
    |e - e_ref| = 3.2e-9 at 64 elements (uniform mesh: 1.1e-7); sigma 5.9e-8, p 2.1e-7 off."""
    case = ("stomatocyte", 0.55, 0.0)
    r, ref = fem64[case], references[case]
    assert r.converged and r.branch_detected == "stomatocyte" and r.adapt_passes == 2
    assert abs(r.energy - ref["energy"]) < 1e-8
    assert abs(r.tension - ref["tension"]) < 2e-7 and abs(r.pressure - ref["pressure"]) < 6e-7
    assert abs(r.area - 4 * np.pi) < 1e-10 and abs(r.volume - case[1] * 4 * np.pi / 3) < 1e-10
    assert abs(statics.neck_radius(r.curve, r.x) - ref["neck_radius"]) < 1e-5


def test_pear_against_reference_at_64_elements(references, fem64):
    """The unstable pear at (v, c0) = (0.8, 3) on the branch from the prolate: |e - e_ref| =
    2.2e-9 at 64 elements (1.0e-8 at 48); sigma 1.9e-7, p 4.2e-7 off. The neck is wide (0.34):
    no mesh adaptation."""
    case = ("pear", 0.8, 3.0)
    r, ref = fem64[case], references[case]
    assert r.converged and r.branch_detected == "pear" and r.adapt_passes == 0 and r.elements == 64
    assert abs(r.energy - ref["energy"]) < 1e-8
    assert abs(r.tension - ref["tension"]) < 6e-7 and abs(r.pressure - ref["pressure"]) < 1.2e-6
    assert abs(r.area - 4 * np.pi) < 1e-10 and abs(r.volume - case[1] * 4 * np.pi / 3) < 1e-10
    assert abs(statics.neck_radius(r.curve, r.x) - ref["neck_radius"]) < 1e-5
    # not the prolate it started from: that one is stable and lower in energy
    pro = equilibrium(0.8, 3.0, "prolate", elements=32)
    assert pro.converged and pro.energy < r.energy - 1e-2


def test_mesh_adaptation_gains_on_the_stomatocyte_at_32_elements(references):
    """Measured at 32 elements: 7.8e-6 on the uniform mesh, 1.4e-7 after two adaptation passes."""
    e_ref = references[("stomatocyte", 0.55, 0.0)]["energy"]
    uni = equilibrium(0.55, 0.0, "stomatocyte", elements=32, adapt=0)
    ada = equilibrium(0.55, 0.0, "stomatocyte", elements=32)
    assert uni.converged and ada.converged and uni.adapt_passes == 0 and ada.adapt_passes == 2
    assert 0.0 < ada.energy - e_ref < (uni.energy - e_ref) / 20.0


def test_adapted_mesh_transfers_the_shape_and_grades_toward_the_curvature_jumps():
    """The transferred curve is the old one (sampled positions agree to interpolation accuracy),
    the nodes increase, and the new elements are shortest where the curvature jumps were largest."""
    r = equilibrium(0.55, 0.0, "stomatocyte", elements=32, adapt=0)
    jumps = statics.curvature_jumps(r.curve, r.x)
    new, x = statics.adapted_mesh(r.curve, r.x, 32)
    assert new.elements == 32 and np.all(np.diff(new.nodes) > 0.0)
    # same geometry: the new nodes lie on the old curve (up to the fine-grid arc-length error)
    rn, zn = new.sample(x, new.nodes)
    uu = np.linspace(0.0, 1.0, 20001)
    ro, zo = r.sample(uu)
    dist = np.min(np.hypot(rn[:, None] - ro[None, :], zn[:, None] - zo[None, :]), axis=1)
    assert dist.max() < 1e-3
    # where the old jumps peak, the new elements are shorter than the uniform size
    from membrane_fem import functionals as fn
    le_new = fn.element_lengths(new, x)
    s_peak = np.cumsum(fn.element_lengths(r.curve, r.x))[np.argmax(jumps)]
    k = np.searchsorted(np.cumsum(le_new), s_peak)
    assert le_new[k] < 0.6 * le_new.mean()


def test_curvature_jumps_vanish_for_a_circle_and_neck_radius():
    """The Hermite interpolant of a circle parametrised by arc length has nearly constant k1:
    the jumps are at interpolation level; a sphere has no neck (inf); the waist of the prolate
    at v = 0.8 (r = 0.575) is too wide for adaptation."""
    from membrane_fem.geometry import HermiteCurve

    curve = HermiteCurve(np.linspace(0.0, 1.0, 17))
    t = lambda u: np.pi * u
    x = curve.interpolate(lambda u: (np.sin(t(u)), -np.cos(t(u)), np.pi * np.cos(t(u)),
                                     np.pi * np.sin(t(u))))
    assert statics.curvature_jumps(curve, x).max() < 1e-3
    assert statics.neck_radius(curve, x) == np.inf
    r = equilibrium(0.8, 0.0, "prolate", elements=16)
    assert 0.5 < statics.neck_radius(r.curve, r.x) < r.metrics["max_r"] and r.adapt_passes == 0


def test_prolate_converges_at_measured_order(references):
    """e error at 8, 16, 32 elements: measured orders 5.4, 5.2 (cubic Hermite: h^4 expected
    for a fixed parametrisation; the free tangent lengths do better)."""
    ref = references[("prolate", 0.8, 0.0)]["energy"]
    errs = np.array([equilibrium(0.8, 0.0, "prolate", elements=n).energy - ref
                     for n in (8, 16, 32)])
    assert np.all(errs > 0.0)  # conforming discretisation: discrete minimum lies above
    assert np.all(np.log2(errs[:-1] / errs[1:]) > 4.8)


@pytest.mark.parametrize("case", STATIC_CASES)
def test_branch_is_the_branch_asked(case, fem64):
    r = fem64[case]
    m = shape_metrics(r.curve, r.x)
    assert classify(m) == case[0]
    if case[0] in ("prolate", "oblate"):
        assert abs(m["asymmetry"]) < 1e-9
    elif case[0] == "stomatocyte":
        assert not m["z_monotone"] and m["north_below_top"] > 0.5
    else:
        assert m["z_monotone"] and abs(m["asymmetry"]) > 1e-2


# --- interface ----------------------------------------------------------------------------------

def test_result_interface_and_json():
    t0 = time.perf_counter()
    r = equilibrium(0.8)
    d = r.to_dict()
    for k in ("solver", "branch", "reduced_volume", "c0", "energy", "area", "volume", "tension",
              "pressure", "elements", "degree", "seconds", "converged", "iterations",
              "kkt_residual"):
        assert k in d
    assert d["solver"] == "fem" and d["degree"] == 3 and d["elements"] == 32
    assert 0.0 < d["seconds"] <= time.perf_counter() - t0
    json.dumps(d)  # plain Python scalars
    rr, z = r.sample(np.linspace(0.0, 1.0, 5))
    assert rr.shape == (5,) and rr[0] == 0.0 and rr[-1] == 0.0


@pytest.mark.parametrize("kwargs", [
    dict(reduced_volume=0.0), dict(reduced_volume=1.2), dict(reduced_volume=0.8, degree=4),
    dict(reduced_volume=0.8, elements=2), dict(reduced_volume=0.8, branch="torus"),
    dict(reduced_volume=0.8, branch="pear", c0=0.0), dict(reduced_volume=1.0, branch="stomatocyte"),
    dict(reduced_volume=0.8, parametrisation="none"), dict(reduced_volume=0.8, penalty=-1.0),
    dict(reduced_volume=0.8, adapt=-1), dict(reduced_volume=0.8, adapt=1.5),
    dict(reduced_volume=0.8, adapt=1, parametrisation="seed"),
])
def test_impossible_input_raises_value_error(kwargs):
    with pytest.raises(ValueError):
        equilibrium(**kwargs)


def test_cli_dispatches_to_fem(capsys):
    from verification.cli import main

    assert main(["equilibrium", "--solver", "fem", "-v", "0.8", "--elements", "16", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["solver"] == "fem" and d["converged"] and d["elements"] == 16
    assert main(["equilibrium", "--solver", "fem", "-v", "0.8", "--degree", "5"]) == 2
