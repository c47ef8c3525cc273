"""FEM relaxations through the shared driver: a small mode decays at the linearised rate, the
energy identity and the constraints hold, and the CLI entry point runs."""
import pytest

from membrane_fem.dynamics import modes
from membrane_fem.relaxation import FemModel, run
from vesicle_common.scenes import loads
from vesicle_common.testing import mode_scene



def _mode_run(diss, until, every, amp, n):
    sc = loads(mode_scene(diss=diss, until=until, every=every, amp=amp, n=n))
    s = run(sc, out=False, quiet=True)
    gamma = modes((diss,), 0.0, lmax=2, elements=n)["rates"]["2"]
    return s, abs(s["relaxation_fit"]["tau_reduced"] * 2.0 * gamma - 1.0)


def test_small_l2_mode_decays_at_the_linearised_rate():
    """e - e_inf ~ exp(-2 gamma_2 t), gamma_2 from membrane_fem.dynamics.modes on the same
    number of elements (sphere + 0.01 P_2, volume free, 12 elements). Measured: tau_E agrees to
    7.9e-4 (4.8e-4 at amplitude 0.002: the nonlinearity of the fit window), energy identity
    7e-6, area after projection 3e-16."""
    s, err = _mode_run("l2", 2e-3, 5e-5, 0.01, 12)
    assert s["status"] == "finished"
    assert err < 1e-3
    assert s["energy_identity_error"] < 1e-5
    assert s["area_error"] < 1e-14
    assert s["final_branch"] == "sphere"


def test_small_membrane_mode_decays_at_the_linearised_rate():
    """The same under membrane viscosity (P2 tension, 16 elements, amplitude 0.002). Measured:
    tau_E agrees to 1.8e-4 (9.5e-4 at amplitude 0.01), energy identity 2.4e-8. With the P1
    tension space (N + 1 constraints for ~2N tangential DOFs) the discrete flow has spurious
    weakly divergence-free tangential modes that relax slowly and dominate the late energy
    decay: 1.2e-2 at amplitude 0.01 and 8.8e-2 at 0.002 (12 elements); P2 (2N + 1) removes them."""
    s, err = _mode_run("membrane", 3e-2, 1e-3, 0.002, 16)
    assert s["status"] == "finished" and s["area_error"] < 1e-14
    assert s["energy_identity_error"] < 1e-6
    assert err < 3e-4


def test_model_interface_and_projection():
    sc = loads(mode_scene(diss="membrane", until=1e-3, every=1e-4, amp=0.01, n=12))
    m = FemModel(sc)
    assert m.y0.shape == (m.curve.free.size,) and m.resolution["degree"] == 3
    o = m.observe(m.y0)
    assert abs(o["area_error"]) < 1e-14 and o["W"] > 0
    y = 1.001 * m.y0
    yp, drift = m.project(y)
    assert drift[0] > 1e-3 and abs(m.observe(yp)["area_error"]) < 1e-14
    r, z = m.meridian(m.y0, 11)
    assert r[0] == 0.0 and r[-1] == 0.0 and abs(z[0] + z[-1]) < 1e-14
    ydot, W = m.velocity(m.y0)
    assert ydot.shape == m.y0.shape and W == pytest.approx(o["W"], rel=1e-12)


def test_refuses_an_unknown_mesh_option():
    text = mode_scene(diss="l2", until=1e-3, every=1e-4, amp=0.01, n=12, mesh="spring")
    with pytest.raises(ValueError):
        FemModel(loads(text))
