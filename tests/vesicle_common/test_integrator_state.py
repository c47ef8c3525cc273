"""Integrator checkpoints: get_state / from_state continue a run bit for bit, for every method
(adaptive and fixed step, with a projection, across extend), through a checkpoint file."""
import numpy as np
import pytest

from vesicle_common import checkpoint
from vesicle_common.integrators import METHODS


def stiff(t, y):
    """Nonlinear, mildly stiff (Robertson-like rates scaled down) so that the implicit methods
    reject steps and refresh Jacobians."""
    return np.array([-40.0 * y[0] + 3.0 * y[1] * y[2], 40.0 * y[0] - 3.0 * y[1] * y[2]
                     - 30.0 * y[1] ** 2, 30.0 * y[1] ** 2 + np.sin(t) * 0.1])


def normalise(t, y):
    """A projection (rescale so that the sum stays 1 + 0.1 (1 - cos t)) like the area restore."""
    return y * (1.0 + 0.1 * (1.0 - np.cos(t))) / y.sum()


Y0 = np.array([1.0, 0.0, 0.0])


def make(method, project):
    h = 1e-3 if method in ("euler", "rk4") else None
    return METHODS[method](stiff, 0.0, Y0, 0.05, h=h, rtol=1e-6, atol=1e-9, project=project)


def advance(solver, outputs, record, max_steps=None):
    """Step through the output times 0.05, 0.10, ... (extend at each), recording every step;
    stop after the last output or after ``max_steps`` steps."""
    while max_steps is None or len(record) < max_steps:
        solver.step()
        assert solver.status != "failed", solver.message
        record.append((solver.t, solver.y.copy(), solver.h))
        if solver.status == "finished":
            k = round(solver.t / 0.05)
            if k >= outputs:
                return
            solver.extend((k + 1) * 0.05)


@pytest.mark.parametrize("project", [None, normalise], ids=["plain", "projected"])
@pytest.mark.parametrize("method", list(METHODS))
def test_resume_from_state_is_bit_for_bit(method, project, tmp_path):
    ref = make(method, project)
    full = []
    advance(ref, 6, full)

    assert len(full) > 10
    first = make(method, project)
    part = []
    advance(first, 6, part, max_steps=len(full) // 2 + 1)  # stop mid-run
    checkpoint.write(tmp_path / "c.npz", {"itg": first.get_state()})
    again = METHODS[method].from_state(stiff, checkpoint.read(tmp_path / "c.npz")["itg"],
                                       project=project)
    assert again.nfev == first.nfev  # from_state evaluates nothing
    advance(again, 6, part)
    assert len(part) == len(full)
    for (t1, y1, h1), (t2, y2, h2) in zip(part, full):
        assert t1 == t2 and h1 == h2 and np.array_equal(y1, y2)
    for k in ("nsteps", "nrejected", "nfev", "njev"):
        assert getattr(again, k) == getattr(ref, k), k


def test_state_is_a_copy_and_checked():
    s = make("radau", None)
    s.step()
    st = s.get_state()
    st["y"][0] = 99.0
    assert s.y[0] != 99.0
    assert st["method"] == "radau" and "fun" not in st and "project" not in st
    with pytest.raises(ValueError, match="bdf2"):
        METHODS["radau"].from_state(stiff, make("bdf2", None).get_state())


def robertson(t, y):
    return np.array([-0.04 * y[0] + 1e4 * y[1] * y[2],
                     0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2, 3e7 * y[1] ** 2])


@pytest.mark.parametrize("method", ["bdf2", "radau"])
def test_stiff_resume_after_rejections_and_jacobian_refreshes(method):
    """Robertson's problem to t = 40 (measured: bdf2 333 steps, 2 rejected, 3 Jacobians; radau
    68 steps, 4 rejected, 4 Jacobians): a state taken at every step continues identically."""
    def fresh():
        return METHODS[method](robertson, 0.0, np.array([1.0, 0.0, 0.0]), 40.0, rtol=1e-6,
                               atol=1e-10)

    ref = fresh()
    traj = []
    states = []
    while ref.status == "running":
        states.append(ref.get_state())
        ref.step()
        traj.append(ref.y.copy())
    assert ref.nrejected >= 2 and ref.njev >= 3
    for k in (1, len(states) // 3, len(states) // 2, len(states) - 2):
        s = METHODS[method].from_state(robertson, states[k])
        ys = []
        while s.status == "running":
            s.step()
            ys.append(s.y.copy())
        assert len(ys) == len(traj) - k
        assert all(np.array_equal(a, b) for a, b in zip(ys, traj[k:]))
        assert (s.nsteps, s.nrejected, s.njev, s.nfev) == (ref.nsteps, ref.nrejected, ref.njev,
                                                           ref.nfev)
