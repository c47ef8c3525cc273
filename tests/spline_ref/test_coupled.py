"""The coupled flow with the bulk fluid (spline_ref.stokes + spline_ref.dynamics.flow_velocity):
the exact energy identity at a state, volume conservation, independence of the deflation
constant, the integrated energy identity of short runs (why bdf2 at rtol 1e-6 misses it), and
(slow) the shipped coupled scenes.

Measured (16 elements, degree 4, ellipsoid aspect 1.3, stokes alone, until 0.5 mu_b R0^3/kappa,
reference radau rtol 1e-10): bdf2 rtol 1e-6 leaves the shape's energy within 2e-5 of the
reference (relative to the energy drop) but the dissipated energy Q = ∫ 2 W dt off by 5.0e-4;
the identity error is Q's quadrature error, which accumulates (Q is a pure integral, the shape
error is damped by the stiff flow). Radau at rtol 1e-8: 3.0e-7 per output interval, 1.0e-10
cumulative."""
import numpy as np
import pytest

from spline_ref import dynamics as Dy
from spline_ref import functionals as F
from spline_ref import stokes as St
from spline_ref.basis import SplineBasis
from spline_ref.constraints import pole_map
from spline_ref.geometry import Geometry
from spline_ref.shapes import spheroid

DISSIPATIONS = [("stokes",), ("membrane", "stokes")]


def _curve(elements=12, degree=4, aspect=1.4):
    b = SplineBasis(elements, degree)
    P = spheroid(b, pole_map(b.n), aspect)
    # an up-down asymmetric perturbation (P_3-like), so that no symmetry hides an error
    n = b.n
    u = np.linspace(0, 1, n)
    P[:n] *= 1 + 0.05 * np.sin(np.pi * u) * np.cos(np.pi * u)
    return b, P


@pytest.mark.parametrize("dissipation", DISSIPATIONS)
def test_energy_identity_and_volume_at_a_state(dissipation):
    """dE/dP . Pdot = -2 W to round-off; the volume rate and the local inextensibility vanish;
    measured |rel| ~ 5e-13."""
    b, P = _curve()
    Pd, _, W = Dy.flow_velocity(b, P, dissipation, C0=0.7)
    g = Geometry(b, P)
    dE = F.energy(C0=0.7).gradient(g) @ Pd
    assert W > 0
    assert abs(dE + 2 * W) < 1e-10 * W
    assert abs(Dy.volume_rate(g) @ Pd) < 1e-12 * np.abs(Pd).max()
    assert abs(Dy.area_rate(g) @ Pd) < 1e-12 * np.abs(Pd).max()
    # the bulk part of W is Pdot^T D_st Pdot / 2 >= 0
    D = St.flow_bulk_damping(b, P)
    assert Pd @ D @ Pd > 0


def test_velocity_does_not_depend_on_the_deflation():
    """With the volume constrained the deflation term c (b . Pdot)^2 vanishes on the flow, so the
    velocity must not depend on c (measured: 1e-13 relative)."""
    b, P = _curve()
    g = Geometry(b, P)
    sl = St.single_layer(b)
    L = Dy.flow_constraints(g, ("stokes",))
    f = -F.energy().gradient(g)
    m = L.shape[1]
    out = []
    for c in (0.3, 1.0, 10.0):
        D = St.bulk_damping(sl, P, deflation=c)
        A = np.block([[D, L], [L.T, np.zeros((m, m))]])
        out.append(np.linalg.solve(A, np.concatenate([f, np.zeros(m)]))[: 2 * b.n])
    for v in out[1:]:
        assert np.abs(v - out[0]).max() < 1e-10 * np.abs(out[0]).max()


def test_cached_layer_and_fast_assembly_agree_with_a_fresh_layer():
    b, P = _curve(10, 5)
    D1 = St.flow_bulk_damping(b, P, mu_b=0.3)
    D2 = St.bulk_damping(St.SingleLayer(SplineBasis(10, 5)), P, mu_b=0.3)
    assert np.abs(D1 - D2).max() <= 1e-14 * np.abs(D2).max()
    assert St.single_layer(b) is St.single_layer(SplineBasis(10, 5))


def _short_run(method, rtol, atol, until=0.3):
    from spline_ref import relaxation
    from vesicle_common.scenes import from_dict

    tau = 1e-3 * 1e-18 / 1e-19  # mu_b R0^3 / kappa, s
    sc = from_dict({"name": "ellipsoid-stokes",
                    "initial": {"shape": "ellipsoid", "aspect": 1.3},
                    "physics": {"dissipation": ["stokes"], "constrain_volume": True},
                    "discretization": {"elements": 8, "degree": 4},
                    "integrator": {"method": method, "rtol": rtol, "atol": atol,
                                   "until": until * tau},
                    "output": {"every": 0.05 * tau}})
    return relaxation.run(sc, out=False, quiet=True)


def test_short_coupled_run_keeps_the_energy_identity():
    """8 elements, until 0.3 mu_b R0^3 / kappa: radau rtol 1e-8 measured 2.8e-9 per output
    interval (3.2e-11 cumulative); bdf2 at rtol 1e-6 misses 1e-6 by far (1.5e-2 per interval,
    3.9e-4 cumulative)."""
    s = _short_run("radau", 1e-8, 1e-11)
    assert s["status"] == "finished"
    assert s["energy_identity_error"] < 1e-6
    assert s["area_error"] < 1e-12 and s["volume_error"] < 1e-12
    s2 = _short_run("bdf2", 1e-6, 1e-9)
    assert s2["energy_identity_error"] > 100 * s["energy_identity_error"]


# ------------------------------------------------------------------------- shipped scenes (slow)
#: measured (spline 16/4 for the pears, 24/5 with the adaptive ALE mesh for the stomatocytes;
#: radau rtol 1e-8): pear-stokes finished, identity 4.1e-8; pear-membrane-stokes finished,
#: 1.2e-7; stomatocyte-membrane-stokes finished 5.2e-6 above the reference equilibrium,
#: identity 5.0e-7 per interval (body 5.7e-10); stomatocyte-stokes finished 2.7e-6 above, 1.9e-7
#: (body 3.4e-10; 458 of 1180 attempts rejected, 56 Newton iterates the model could not
#: evaluate); area and volume 3e-16. With the material mesh
#: the two stomatocytes stalled 1e-3 above the graded statics equilibrium.
SCENES = ["pear-stokes", "pear-membrane-stokes", "stomatocyte-stokes",
          "stomatocyte-membrane-stokes"]
#: the stomatocytes' final e above the reference equilibrium (v = 0.55, c0 = 0): measured 5.2e-6
#: (membrane + stokes); ~2e-6 of it is the decay left at the energy_tol stop
STOMATOCYTE_GAP = 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENES)
def test_shipped_coupled_scene(name, tmp_path):
    from spline_ref import relaxation

    s = relaxation.run(name, out=tmp_path, quiet=True)
    assert s["energy_identity_error"] <= 1e-6
    assert s["area_error"] < 1e-10 and s["volume_error"] < 1e-10
    assert (tmp_path / "energy.png").exists() and (tmp_path / "shapes.png").exists()
    assert s["status"] == "finished", s["message"]
    if name.startswith("stomatocyte"):
        from verification.reference import equilibrium as reference

        assert s["final_branch"] == "stomatocyte"
        gap = s["final_energy"] - reference(0.55, 0.0, "stomatocyte").energy
        assert 0.0 < gap < STOMATOCYTE_GAP
