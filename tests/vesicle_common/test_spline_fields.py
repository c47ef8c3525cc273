"""spline_ref.fields (the VTU point fields of the spline flow): at an equilibrium the tension is
the static sigma and the traction balances it, f_n = p - sigma H (both converge with the mesh);
away from equilibrium v_n is the normal velocity of the flow (its integrals are the volume and
area rates of the control point velocity)."""
import numpy as np
import pytest

from spline_ref import dynamics as Dy
from spline_ref import functionals as F
from spline_ref.geometry import Geometry
from spline_ref.relaxation import SplineModel
from vesicle_common import scenes as Sc

EQ = """
[initial]
shape = "equilibrium"
branch = "prolate"
reduced_volume = 0.8
[physics]
dissipation = ["{diss}"]
[discretization]
elements = {el}
degree = 5
"""


def equilibrium_errors(diss, el, m=401):
    model = SplineModel(Sc.loads(EQ.format(diss=diss, el=el)))
    eq = model.info["equilibrium"]
    f = model.fields(model.y0, m)
    sig, p = eq["tension"], eq["pressure"]
    u = np.linspace(0, 1, m)
    inner = (u > 0.05) & (u < 0.95)
    dev = np.abs(f["traction"] - (p - sig * f["H"]))
    return {"tension": np.abs(f["tension"] - sig).max(), "traction": dev.max(),
            "traction_inner": dev[inner].max(), "p": p, "sigma": sig, "f": f}


def test_fields_have_the_documented_names_and_shapes():
    model = SplineModel(Sc.loads(EQ.format(diss="l2", el=12)))
    f = model.fields(model.y0, 57)
    assert sorted(f) == ["H", "tension", "traction", "v_n", "v_t"]
    assert all(v.shape == (57,) and np.all(np.isfinite(v)) for v in f.values())


@pytest.mark.parametrize("diss", ["l2", "membrane"])
def test_equilibrium_tension_and_traction_balance(diss):
    """Measured (prolate v = 0.8, degree 5; sigma = -5.111, p = -12.778):
    L2 tension (one multiplier) |sigma_field - sigma| 1.4e-5 (12 el.) -> 7e-10 (24);
    membrane tension field 6.7e-2 -> 2.8e-3 -> 1.3e-4 (12, 24, 48: ratio ~22 per halving);
    traction - (p - sigma H), max over all samples 5.25 -> 0.435 -> 0.152 (the dS-weighted
    projection is weakest at the poles, r -> 0), for 0.05 < u < 0.95: 0.168 -> 8.1e-3 -> 1.3e-3."""
    c, f = equilibrium_errors(diss, 12), equilibrium_errors(diss, 24)
    if diss == "l2":
        assert f["tension"] < 1e-8 * abs(f["sigma"])
        assert np.ptp(f["f"]["tension"]) == 0.0
    else:
        assert c["tension"] / f["tension"] > 10 and f["tension"] < 1e-3 * abs(f["sigma"])
    assert c["traction_inner"] / f["traction_inner"] > 10
    assert c["traction"] / f["traction"] > 5
    assert f["traction_inner"] < 1e-3 * abs(f["p"])


def test_normal_velocity_integrates_to_the_volume_and_area_rates():
    """Away from equilibrium (P_2 mode, amplitude 0.3, L2 flow at free volume, area fixed):
    ∫ v_n dS = -dV/dt and ∫ H v_n dS = -dS/dt = 0 (n inward), trapezoidal rule on 4001 samples;
    the exact rates are dV/dP . Pdot and dS/dP . Pdot of the spline velocity. Measured relative
    errors 2.1e-6, 5.6e-6 (1001 samples) and 1.3e-7, 3.5e-7 (4001): the trapezoidal rule's h^2."""
    sc = Sc.loads('[initial]\nshape = "mode"\nl = 2\namplitude = 0.3\n[physics]\n'
                  'dissipation = ["l2"]\nconstrain_volume = false\n[discretization]\n'
                  'elements = 16\ndegree = 5\n')
    model = SplineModel(sc)
    P = model.y0
    m = 4001
    f = model.fields(P, m)
    u = np.linspace(0, 1, m)
    B = model.basis.evaluate(u, 1)
    n = model.basis.n
    r, r1, z1 = B[0] @ P[:n], B[1] @ P[:n], B[1] @ P[n:]
    dS = 2 * np.pi * r * np.hypot(r1, z1)
    Pdot = Dy.flow_velocity(model.basis, P, **model.kw)[0]
    g = Geometry(model.basis, P)
    dV = F.volume().gradient(g) @ Pdot
    dA = F.area().gradient(g) @ Pdot
    assert abs(dV) > 1.0  # the volume changes: the check is not 0 = 0
    assert abs(np.trapezoid(f["v_n"] * dS, u) + dV) < 1e-6 * abs(dV)
    assert abs(np.trapezoid(f["H"] * f["v_n"] * dS, u) + dA) < 1e-6 * abs(dV)
    assert abs(dA) < 1e-10 * abs(dV)
