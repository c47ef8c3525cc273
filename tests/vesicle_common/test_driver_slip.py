"""The driver's second quadrature for a model whose observe() reports W_slip (a slip that lowers
E besides the physical dissipation, dE/dt = -2 W - 2 W_slip): the identity with the slip's share,
the slip's own dissipation, the fallback without velocity_slip, resume bit for bit, and a model
reporting W_slip = None run exactly as one without the key."""
import json

import numpy as np
import pytest

from vesicle_common import driver
from vesicle_common import scenes as Sc
from vesicle_common.testing import EllipseToy

SCENE = """
name = "toy-slip"
[physics]
dissipation = ["l2"]
[integrator]
method = "{method}"
rtol = 1e-8
atol = 1e-11
until = 0.02
[output]
every = 0.003
"""


class SlipToy(EllipseToy):
    """y = (A, B), the ellipse r = A sin(theta), z = -B cos(theta); A' = 1 - A, B' = 1 - B and
    e = E / 8 pi = 1 + ((A - 1)^2 + (B - 1)^2) / 2, so de/dt = -(A')^2 - (B')^2. ``slip``:
    W = 4 pi (A')^2 is the physical part, W_slip = 4 pi (B')^2 the slip's (dE/dt = -2 W -
    2 W_slip), "none" the
    model reports W_slip = None (W the whole), "absent" no W_slip key. ``fast``: with the
    velocity_slip method (else the driver takes W_slip from observe). ``interrupt_at``: raise
    KeyboardInterrupt at that evaluation of the flow."""

    def __init__(self, slip="split", fast=True, interrupt_at=None):
        self.slip, self.calls, self.interrupt_at = slip, 0, interrupt_at
        self.y0 = np.array([1.6, 0.7])
        if fast and slip == "split":
            self.velocity_slip = self._velocity_slip

    def _rates(self, y):
        v = np.array([1.0 - y[0], 1.0 - y[1]])
        if self.slip == "split":
            return v, 4 * np.pi * v[0] ** 2, 4 * np.pi * v[1] ** 2
        return v, 4 * np.pi * v @ v, None

    def _velocity_slip(self, y):
        self.calls += 1
        if self.interrupt_at is not None and self.calls == self.interrupt_at:
            raise KeyboardInterrupt
        return self._rates(y)

    def velocity(self, y):
        if not hasattr(self, "velocity_slip"):
            self.calls += 1
            if self.interrupt_at is not None and self.calls == self.interrupt_at:
                raise KeyboardInterrupt
        return self._rates(y)[:2]

    def observe(self, y):
        v, W, Ws = self._rates(y)
        o = {"e": 1.0 + 0.5 * ((y[0] - 1) ** 2 + (y[1] - 1) ** 2), "W": W, "area_error": 0.0,
             "volume_error": 0.0, "reduced_volume": 1.0}
        if self.slip != "absent":
            o["W_slip"] = Ws
        return o


@pytest.fixture(autouse=True)
def no_pictures():
    with driver.options(plots=False, surfaces=False):
        yield


def scene(method="radau"):
    return Sc.loads(SCENE.format(method=method))


def test_identity_with_the_slip_share_and_the_slip_dissipation(tmp_path):
    s = driver.run(SlipToy(), scene(), tmp_path / "a", quiet=True)
    assert s["status"] == "finished"
    # exact: e(t) - e0 = -((A0 - 1)^2 + (B0 - 1)^2)(1 - exp(-2t)) / 2, the slip's share
    # (B0 - 1)^2 / ((A0 - 1)^2 + (B0 - 1)^2) = 0.09 / 0.45 of every interval. Bounds: the
    # scene's rtol 1e-8 (measured with Radau: 3.7e-13 and 9.3e-14 absolute in the two
    # dissipations, 2.9e-11 relative in W_slip, 2e-12 in the slip's total, 2.8e-11 identity)
    tr = np.load(tmp_path / "a" / "trajectory.npz")
    t = tr["times_reduced"]
    drop = 0.5 * (1.0 - np.exp(-2.0 * t))
    assert np.allclose(tr["dissipated"], 0.36 * drop, rtol=1e-8, atol=1e-12)
    assert np.allclose(tr["dissipated_slip"], 0.09 * drop, rtol=1e-8, atol=1e-12)
    assert np.allclose(tr["W_slip"], 4 * np.pi * 0.09 * np.exp(-2.0 * t), rtol=1e-8)
    assert s["slip_dissipation"] == pytest.approx(0.09 * drop[-1], rel=1e-8)
    assert s["slip_dissipation_fraction"] == pytest.approx(0.2, rel=1e-8)
    assert s["slip_dissipation_max_interval_fraction"] == pytest.approx(0.2, rel=1e-8)
    # with the slip's share the identity holds to the integrator's accuracy; without, the
    # missing share is 0.09 / 0.36 = 0.25 of the W-only dissipation in every interval and
    # 0.2 of the energy drop (measured 1.4e-10 and 6e-12 relative off those)
    assert s["energy_identity_error"] < 1e-8
    assert s["energy_identity_error_without_slip"] == pytest.approx(0.25, rel=1e-8)
    assert s["energy_identity_error_cumulative_without_slip"] == pytest.approx(0.2, rel=1e-8)
    assert "W_slip" in s["energy_identity_kind"]


def test_observe_fallback_gives_the_same_run(tmp_path):
    a = driver.run(SlipToy(), scene(), tmp_path / "a", quiet=True)
    b = driver.run(SlipToy(fast=False), scene(), tmp_path / "b", quiet=True)
    assert a["final_energy"] == b["final_energy"] and a["nfev"] == b["nfev"]
    assert a["slip_dissipation"] == b["slip_dissipation"]


def test_W_slip_none_runs_exactly_as_a_model_without_it(tmp_path):
    a = driver.run(SlipToy("none"), scene(), tmp_path / "a", quiet=True)
    b = driver.run(SlipToy("absent"), scene(), tmp_path / "b", quiet=True)
    ta, tb = np.load(tmp_path / "a" / "trajectory.npz"), np.load(tmp_path / "b" /
                                                                 "trajectory.npz")
    assert ta.files == tb.files and "dissipated_slip" not in ta.files
    for k in ta.files:
        assert np.array_equal(ta[k], tb[k], equal_nan=True), k
    drop = ("seconds", "out", "checkpoint")
    assert {k: v for k, v in a.items() if k not in drop} == \
        {k: v for k, v in b.items() if k not in drop}
    assert not any("slip" in k for k in a)


@pytest.mark.parametrize("method", ["radau", "rk45"])
def test_interrupt_then_resume_keeps_the_slip_series(method, tmp_path):
    ref = driver.run(SlipToy(), scene(method), tmp_path / "ref", quiet=True)
    with driver.options(checkpoint_steps=3):
        with pytest.raises(KeyboardInterrupt):
            driver.run(SlipToy(interrupt_at=ref["nfev"] // 2), scene(method), tmp_path / "cut",
                       quiet=True)
    part = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert part["status"] == "interrupted" and 0 < part["steps"] < ref["steps"]
    res = driver.run(SlipToy(), scene(method), tmp_path / "cut", quiet=True, resume=True)
    assert res["resumed"] == 1 and res["status"] == "finished"
    for k in ("steps", "nfev", "final_energy", "slip_dissipation", "energy_identity_error"):
        assert res[k] == ref[k], k
    a, b = np.load(tmp_path / "ref" / "trajectory.npz"), np.load(tmp_path / "cut" /
                                                                  "trajectory.npz")
    assert "dissipated_slip" in a.files
    for k in a.files:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_resume_refuses_a_checkpoint_of_the_other_kind(tmp_path):
    driver.run(SlipToy("absent"), scene(), tmp_path / "a", quiet=True)
    with pytest.raises(ValueError, match="slip"):
        driver.run(SlipToy(), scene(), tmp_path / "a", quiet=True, resume=True)


def test_a_model_declaring_a_slip_share_limit_fails_above_it(tmp_path):
    """The toy's slip takes 0.09 / 0.45 = 0.2 of every interval: finished without a declared
    limit (above), "failed: slip share" with limit 0.1, finished with 0.3."""
    low = SlipToy()
    low.slip_share_limit = 0.1
    s = driver.run(low, scene(), tmp_path / "low", quiet=True)
    assert s["status"] == "failed: slip share" and "2.00e-01" in s["message"]
    assert s["relaxation_time"] is None
    high = SlipToy()
    high.slip_share_limit = 0.3
    assert driver.run(high, scene(), tmp_path / "high", quiet=True)["status"] == "finished"
