"""The FEM slip's Hessian along the constrained reparametrisations (SlavedSlip._curvature):
it is the second derivative of F = E + w P_s along a path that reparametrises the curve and
keeps the constraints to second order, and for E alone it vanishes as the mesh is refined
(E is reparametrisation invariant in the continuum), which the straight-line Hessian does not."""
import numpy as np
import pytest

from membrane_fem import functionals as fn
from membrane_fem.dynamics import Flow, FlowOperator
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.relaxation import SlavedSlip, reparametrisation_directions
from vesicle_common.slip import null_combinations


def _mode_shape(elements, skew=0.0):
    """r(theta) = 1 + 0.2 P_2(cos theta), off equilibrium (its bending force is not balanced by
    a tension and a pressure), parametrised by theta = pi (u + skew sin 2 pi u)."""
    curve = HermiteCurve(make_nodes(elements))

    def shape(u):
        th = np.pi * (u + skew * np.sin(2 * np.pi * u))
        dth = np.pi * (1 + 2 * np.pi * skew * np.cos(2 * np.pi * u))
        R = 1 + 0.1 * (3 * np.cos(th) ** 2 - 1)
        dR = -0.6 * np.cos(th) * np.sin(th)
        return (R * np.sin(th), -R * np.cos(th), (dR * np.sin(th) + R * np.cos(th)) * dth,
                (-dR * np.cos(th) + R * np.sin(th)) * dth)

    return curve, curve.interpolate(shape)


def _slip(curve, volume, dissipation=("membrane",), **kw):
    return SlavedSlip(FlowOperator(curve, Flow(dissipation=dissipation, volume=volume)), volume,
                      **kw)


@pytest.mark.parametrize("volume", [True, False])
def test_curvature_is_the_second_derivative_along_the_constrained_path(volume):
    """b^T (Sf^T H Sf + Kc) b against the second central difference of F along x + eps v +
    eps^2 w / 2, v = Sf b, w = S(v) b_r + R beta with beta such that the constraints hold to
    second order (checked: their change is O(eps^3)). Volume free: the translation constraint
    (int z dS) with its rigid-shift compensation. The plain second difference converges to it
    like eps^2 (8e-7 / 3e-6 relative at the step below)."""
    curve, x = _mode_shape(10, skew=0.04)
    sl = _slip(curve, volume, spacing=0.5)
    fr = curve.free
    q = curve.jet(x)
    Sf, C = sl.frame(x, q)
    N = null_combinations(Sf, C)
    k = C.shape[1]
    ns = Sf.shape[1] - k
    gE, g, H = sl._derivatives(x, q)
    HC = sl._constraint_hessians(q)
    Kc = sl._curvature(x, Sf, C, g, HC)
    names = ["area"] + (["volume"] if volume else []) + ([] if volume else ["zmoment"])
    rng = np.random.default_rng(5)
    for _ in range(3):
        b = N @ rng.standard_normal(N.shape[1])
        v = Sf @ b
        vf = np.zeros(curve.ndof)
        vf[fr] = v
        wr = reparametrisation_directions(curve, vf, sl.D2)[fr] @ b[:ns]
        R = Sf[:, ns:]
        beta = np.linalg.solve(C.T @ R, -np.array([v @ h @ v for h in HC]) - C.T @ wr)
        w = wr + R @ beta

        def at(eps):
            z = x.copy()
            z[fr] += eps * v + 0.5 * eps**2 * w
            return z

        def second(eps):
            F = [fn.energy(curve, at(e), 0.0) + sl.spacing * fn.spacing_penalty(curve, at(e))[0]
                 for e in (-eps, 0.0, eps)]
            return (F[0] - 2 * F[1] + F[2]) / eps**2

        eps = 1e-3 / np.abs(v).max()
        d2 = (4.0 * second(eps / 2) - second(eps)) / 3.0  # Richardson: the eps^2 error out
        assert b @ (Sf.T @ H @ Sf + Kc) @ b == pytest.approx(d2, rel=1e-7)
        for name in names:  # the path keeps the constraints to second order
            c = [fn.value(curve, at(e), name) for e in (-eps, 0.0, eps)]
            assert abs(c[0] - 2 * c[1] + c[2]) < 1e-7 * abs(c[1]) + 1e-12


def test_energy_hessian_along_reparametrisations_vanishes_under_refinement():
    """E alone (spacing weight 0), the shape off equilibrium, volume constrained: the smallest
    eigenvalue of K falls like h^3 with the curvature term (measured -9.9e-2, -1.4e-2, -2.0e-3
    at 8, 16, 32 elements) and stays of the order of the unbalanced force without it (-0.51,
    -0.39, -0.22): the straight-line Hessian carries -g . (second-order reparametrisation)."""
    got = {}
    for el in (8, 16, 32):
        curve, x = _mode_shape(el)
        for curv in (True, False):
            K = _slip(curve, True, spacing=0.0, curvature=curv)._stiffness(x)[3]
            got[el, curv] = np.linalg.eigvalsh(0.5 * (K + K.T))[0]
    for a, b in ((8, 16), (16, 32)):
        assert got[a, True] < 0 and got[b, True] < 0
        assert got[a, True] / got[b, True] > 5.0  # at least h^2.3
        assert got[b, False] < -0.1
    assert abs(got[32, True]) < 0.02 * abs(got[32, False])
