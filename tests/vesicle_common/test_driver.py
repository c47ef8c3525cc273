"""The relaxation driver on a toy model (an ellipse whose semi-axes follow a given velocity):
failures mid-run keep the last good state; interrupt + resume is bit for bit; the fallback
surface fields; the progress line; bad resumes."""
import json

import numpy as np
import pytest

from vesicle_common import checkpoint, driver
from vesicle_common import scenes as Sc
from vesicle_common.testing import EllipseToy

SCENE = """
name = "toy"
[physics]
dissipation = ["l2"]
[integrator]
method = "{method}"
rtol = 1e-8
atol = 1e-11
until = 0.02
[output]
every = 0.003
"""  # tau = mu_hat R0^4 / kappa = 1e-2 s: outputs every 0.3 tau up to 2 tau


#: width (in tau) of the toy's fast regular event (mode "flash")
FLASH_WIDTH = 1e-6


class Toy(EllipseToy):
    """y = (A, B): meridian r = A sin(theta), z = -B cos(theta). ``mode``: "decay" (A, B relax
    to 1 exponentially, A' = 1 - A, B' = 1 - B), "shrink" (A' = -1: r < 0 after t = A0), "nan"
    / "raise" (as shrink, but the velocity is NaN / raises once A < 0.5), "fold" (as shrink, but
    the meridian is a sphere whose north pole sinks by 4 (1 - A), crossing the south cap once
    A < 0.6), "blowup" (B' = B^2: a finite-time singularity at t = 1/B0; the meridian is a
    sphere of radius A with an equatorial neck of radius 0.7 A / B, pinching), "flash" (y = (A,
    B, c), c' = 1: B jumps by 0.3 around c = 0.5 at the Lorentzian rate
    0.3 (w / pi) / ((c - 0.5)^2 + w^2), w = 1e-6 tau: a fast regular event, the ellipse stays
    smooth). ``interrupt_at``: raise KeyboardInterrupt at that velocity call."""

    def __init__(self, mode="decay", y0=(1.6, 0.7), interrupt_at=None):
        self.mode, self.y0, self.calls, self.interrupt_at = mode, np.array(y0, float), 0, \
            interrupt_at

    def velocity(self, y):
        self.calls += 1
        if self.interrupt_at is not None and self.calls == self.interrupt_at:
            raise KeyboardInterrupt
        A, B = y[:2]
        if self.mode == "decay":
            v = np.array([1 - A, 1 - B])
        elif self.mode == "blowup":  # B' = B^2 from B = 0.7: infinite at t = 1/0.7 tau
            v = np.array([0.0, B * B])
        elif self.mode == "flash":
            w = FLASH_WIDTH
            v = np.array([0.0, 0.3 * (w / np.pi) / ((y[2] - 0.5) ** 2 + w * w), 1.0])
        else:
            v = np.array([-1.0, 0.0])
            if A < 0.5 and self.mode == "nan":
                v[0] = np.nan
            if A < 0.5 and self.mode == "raise":
                raise np.linalg.LinAlgError("singular matrix")
        return v, 0.5 * v @ v

    def observe(self, y):
        v = self.velocity(y)[0] if self.mode == "decay" else np.array([-1.0, 0.0])
        self.calls -= self.mode == "decay"  # observation is not a step's evaluation
        return {"e": 1.0 + 0.5 * ((y[0] - 1) ** 2 + (y[1] - 1) ** 2), "W": 0.5 * v @ v,
                "area_error": 0.0, "volume_error": 0.0, "reduced_volume": 1.0}

    def meridian(self, y, m):
        th = np.linspace(0, np.pi, m)
        if self.mode == "fold":  # the north pole sinks by 4 (1 - A): through the bottom at A < 0.6
            dent = 4 * (1 - y[0]) * np.exp(-(((np.pi - th) / (0.25 * np.pi)) ** 2))
            return np.sin(th), -np.cos(th) - dent
        if self.mode == "blowup":  # an equatorial neck of radius 0.7 A / B
            pinch = 1.0 - (1.0 - 0.7 / y[1]) * np.exp(-(((th - 0.5 * np.pi) / 0.35) ** 2))
            return y[0] * np.sin(th) * pinch, -y[0] * np.cos(th)
        return super().meridian(y, m)


@pytest.fixture(autouse=True)
def no_pictures():
    """Pictures only where a test asks for them (matplotlib costs ~1 s per run)."""
    with driver.options(plots=False, surfaces=False):
        yield


def scene(method="rk45"):
    return Sc.loads(SCENE.format(method=method))


def loads_every_file(d):
    """Every file in the run folder (recursively) opens with its reader; no temporaries."""
    return driver.read_outputs(d)


def test_crossing_the_axis_stops_with_the_last_good_output(tmp_path):
    with driver.options(plots=True, surfaces=True):
        s = driver.run(Toy("shrink", y0=(1.0, 1.0)), scene(), tmp_path, quiet=True)
    assert s["status"] == "failed: curve crosses the axis"
    assert "last good output t = 9.000000e-03 s" in s["message"]  # A = 0.1 at 0.9 tau
    d = np.load(tmp_path / "trajectory.npz")
    assert np.allclose(d["times_s"], [0, 0.003, 0.006, 0.009])
    assert np.all(d["r"][:, 1:-1] > 0)
    ck = checkpoint.read(tmp_path / "checkpoint.npz")
    assert ck["status"] is None and ck["integrator"]["t"] == pytest.approx(0.9)
    assert len(ck["trajectory"]["T"]) == 4 and ck["integrator"]["status"] == "running"
    assert "summary.json" in loads_every_file(tmp_path)


def test_curve_crossing_itself_stops_the_run(tmp_path):
    s = driver.run(Toy("fold", y0=(1.0, 1.0)), scene(), tmp_path, quiet=True)
    assert s["status"] == "failed: curve crosses itself"
    d = np.load(tmp_path / "trajectory.npz")
    assert np.allclose(d["times_s"], [0, 0.003])  # A = 0.7 passes; A = 0.4 crosses itself
    assert checkpoint.read(tmp_path / "checkpoint.npz")["integrator"]["t"] == pytest.approx(0.3)


@pytest.mark.parametrize("mode,status", [("nan", "failed: step-size collapse"),
                                         ("raise", "failed: model error")])
def test_failure_inside_a_step_keeps_the_last_accepted_step(mode, status, tmp_path):
    s = driver.run(Toy(mode, y0=(1.0, 1.0)), scene(), tmp_path, quiet=True)
    assert s["status"] == status, s["message"]
    ck = checkpoint.read(tmp_path / "checkpoint.npz")
    A = ck["integrator"]["y"][0]
    assert np.isfinite(A) and A >= 0.5  # the last accepted state (A = 0.5 is where it breaks)
    assert ck["integrator"]["t"] == ck["trajectory"]["step_t"][-1]
    if mode == "nan":
        assert A < 0.5 + 1e-6  # the steps shrank onto the singular point
    if mode == "raise":
        assert "LinAlgError" in s["message"] and "singular" in s["message"]
    loads_every_file(tmp_path)


@pytest.mark.parametrize("method", ["rk45", "bdf2", "radau"])
def test_interrupt_then_resume_is_bit_for_bit(method, tmp_path):
    ref = driver.run(Toy(), scene(method), tmp_path / "ref", quiet=True)
    assert ref["status"] == "finished"
    toy = Toy(interrupt_at=ref["nfev"] // 2)
    with driver.options(checkpoint_steps=5):
        with pytest.raises(KeyboardInterrupt):
            driver.run(toy, scene(method), tmp_path / "cut", quiet=True)
    part = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert part["status"] == "interrupted" and 0 < part["steps"] < ref["steps"]
    loads_every_file(tmp_path / "cut")
    with driver.options(resume=True):
        res = driver.run(Toy(), scene(method), tmp_path / "cut", quiet=True)
    assert res["resumed"] == 1 and res["status"] == "finished"
    for k in ("steps", "rejected", "nfev", "njev", "final_energy", "outputs"):
        assert res[k] == ref[k], k
    a, b = np.load(tmp_path / "ref" / "trajectory.npz"), np.load(tmp_path / "cut" /
                                                                  "trajectory.npz")
    for k in a.files:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    # resuming a finished run rewrites its outputs and changes nothing
    again = driver.run(Toy(), scene(method), tmp_path / "cut", quiet=True, resume=True)
    assert again["steps"] == ref["steps"] and again["final_energy"] == ref["final_energy"]


def test_fallback_surfaces_carry_H_from_the_meridian(tmp_path):
    pv = pytest.importorskip("pyvista")
    with driver.options(surfaces=True):
        s = driver.run(Toy(), scene(), tmp_path, quiet=True)
    assert s["surface"]["fields"] == ["H"] and "mean_curvature" in s["surface"]["fields_from"]
    reader = pv.PVDReader(s["surface"]["pvd"])
    assert len(reader.time_values) == s["outputs"]
    reader.set_active_time_value(reader.time_values[-1])
    H = reader.read()[0].point_data["H"]
    A, B = np.load(tmp_path / "trajectory.npz")["state"][-1]
    th = np.linspace(0, np.pi, driver.SURFACE_POINTS)
    a = np.sqrt(A**2 * np.cos(th) ** 2 + B**2 * np.sin(th) ** 2)
    exact = A * B / a**3 + B / (A * a)  # ellipse: k1 + k2
    assert abs(H.min() - exact.min()) < 1e-3 * exact.max()
    assert abs(H.max() - exact.max()) < 1e-3 * exact.max()


def test_bad_starts_and_resumes(tmp_path):
    with pytest.raises(ValueError, match="initial shape is unusable.*axis"):
        driver.run(Toy(y0=(-1.0, 1.0)), scene(), tmp_path, quiet=True)
    with pytest.raises(ValueError, match="no checkpoint"):
        driver.run(Toy(), scene(), tmp_path / "none", quiet=True, resume=True)
    driver.run(Toy(), scene(), tmp_path / "a", quiet=True)
    with pytest.raises(ValueError, match="another scene"):
        driver.run(Toy(), scene("bdf2"), tmp_path / "a", quiet=True, resume=True)
    with pytest.raises(ValueError, match="initial state differs"):
        driver.run(Toy(y0=(1.5, 0.7)), scene(), tmp_path / "a", quiet=True, resume=True)
    with pytest.raises(TypeError):
        with driver.options(resum=True):
            pass


def test_progress_line(tmp_path, capsys, monkeypatch):
    driver.run(Toy(), scene(), False, quiet=True)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(driver, "PROGRESS_LOG_SECONDS", 0.0)
    driver.run(Toy(), scene(), False, quiet=False)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) > 5 and all(ln.startswith("[toy] ") for ln in lines)
    assert "\r" not in "".join(lines)  # stderr is not a terminal here: plain lines
    assert "t = " in lines[0] and " e = " in lines[0] and "h = " in lines[0] and "steps" in lines[0]
    assert lines[-1].startswith("[toy] finished")


def test_finite_time_singularity_stops_as_step_size_collapse(tmp_path):
    """B' = B^2 blows up at t = 1/0.7 tau = 1.43e-2 s: the adaptive steps shrink without bound
    and the run stops as a step-size collapse soon after, not at max_wall."""
    sc = Sc.loads(SCENE.format(method="rk45").replace("until = 0.02", "until = 0.05"))
    s = driver.run(Toy("blowup"), sc, tmp_path, quiet=True)
    assert s["status"] == "failed: step-size collapse", s["message"]
    assert "finite-time singularity" in s["message"]
    import re

    t_stop = float(re.search(r"at t = ([0-9.e+-]+) s", s["message"]).group(1))
    assert 0.0135 < t_stop <= 1 / 0.7 * 1e-2
    d = np.load(tmp_path / "trajectory.npz")
    assert d["times_s"][-1] <= 0.012 + 1e-15  # outputs up to the last good one


def test_a_fast_regular_event_is_not_a_collapse(tmp_path, monkeypatch):
    """The toy's "flash": B jumps by 0.3 within ~1e-6 tau while the ellipse stays smooth; the
    steps fall below both collapse thresholds (COLLAPSE_RATIO of the largest step and
    COLLAPSE_STEP viscous times, over a window of COLLAPSE_STEPS steps) and recover. The
    geometry (no feature below COLLAPSE_SCALE R0, none shrinking) lets the run go on to the
    end; the old step-only rule stopped it. The toy takes only ~150 steps in all (70 of them
    below 1e-6 tau, in the event), so the window is shortened to 20 steps."""
    monkeypatch.setattr(driver, "COLLAPSE_STEPS", 20)
    s = driver.run(Toy("flash", y0=(1.0, 0.85, 0.0)), scene(), tmp_path, quiet=True)
    assert s["status"] == "finished", s["message"]
    d = np.load(tmp_path / "trajectory.npz")
    h = d["step_sizes_s"] / 1e-2  # reduced (tau = 1e-2 s)
    med = np.array([np.median(h[k - driver.COLLAPSE_STEPS:k])
                    for k in range(driver.COLLAPSE_STEPS, h.size + 1)])
    collapsed = med < np.minimum(driver.COLLAPSE_RATIO * np.maximum.accumulate(h)[
        driver.COLLAPSE_STEPS - 1:], driver.COLLAPSE_STEP)
    assert collapsed.any()  # the step rule alone would have stopped the run
    assert d["state"][-1][1] == pytest.approx(1.15, abs=1e-6)  # the event went through


def test_collapse_geometry_of_sampled_meridians():
    """_collapse_geometry: the narrowest neck (an interior local minimum of r away from the pole
    caps) and the smallest circumradius of consecutive samples. A sphere of radius 2 has no neck
    (inf) and radius of curvature ~2; so has a cap sampled densely near its pole, whose r is
    small at the tenth sample but falls monotonically (the slaved stomatocyte-membrane-free's
    cup at its snap-through, which the former "smallest r away from the caps" called a 0.067 R0
    neck); a dumbbell has its neck; an ellipse with semi-axes 1 (r) and 3 (z) has radius of
    curvature 1/3 at the poles."""
    th = np.linspace(0.0, np.pi, 2001)
    neck, rc = driver._collapse_geometry(2 * np.sin(th), -2 * np.cos(th))
    assert neck == np.inf
    assert rc == pytest.approx(2.0, rel=1e-6)
    graded = np.pi * np.linspace(0.0, 1.0, 2001) ** 3  # a fifth of the samples within 0.03 rad
    neck, _ = driver._collapse_geometry(np.sin(graded), -np.cos(graded))
    assert neck == np.inf and np.sin(graded[200]) < 0.01
    waist = np.sin(th) * (1.0 - 0.9 * np.exp(-((th - np.pi / 2) / 0.2) ** 2))
    neck, _ = driver._collapse_geometry(waist, -np.cos(th))
    assert neck == pytest.approx(0.1, rel=1e-6)
    neck, rc = driver._collapse_geometry(np.sin(th), -3 * np.cos(th))
    assert rc == pytest.approx(1.0 / 3.0, rel=1e-3)
