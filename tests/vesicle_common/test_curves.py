"""vesicle_common.curves: the catalogue of unusable meridians, and the fallback H."""
import numpy as np
import pytest

from vesicle_common.curves import mean_curvature, problem

S = np.linspace(0.0, 1.0, 301)


def sphere(m=201, R=1.0):
    th = np.linspace(0.0, np.pi, m)
    r = R * np.sin(th)
    r[[0, -1]] = 0.0
    return r, -R * np.cos(th)


def cup(depth):
    """A sphere whose north pole is pushed down by ``depth``: an invagination (stomatocyte-like,
    z not monotone) for moderate depth, a curve through its own bottom for a deep one."""
    r = np.sin(np.pi * S)
    r[[0, -1]] = 0.0
    return r, -np.cos(np.pi * S) - depth * np.exp(-(((1 - S) / 0.25) ** 2))


def test_good_curves_pass():
    assert problem(*sphere()) is None
    r, z = cup(1.6)
    assert np.any(np.diff(z) < 0)  # invaginated, not monotone: still a valid vesicle
    assert problem(r, z) is None
    r, z = sphere()
    assert problem(3 * r, 0.5 * z) is None  # oblate
    # straight (collinear) stretches: a cylinder with caps is not a self-crossing
    th = np.linspace(0, np.pi / 2, 30)
    rc = np.concatenate([np.sin(th), np.ones(40), np.sin(th[::-1])])
    zc = np.concatenate([-np.cos(th) - 2, np.linspace(-2, 2, 42)[1:-1], np.cos(th[::-1]) + 2])
    rc[[0, -1]] = 0.0
    assert problem(rc, zc) is None


@pytest.mark.parametrize("case,needle", [
    ("deep cup", "crosses itself"),
    ("negative r", "crosses the axis"),
    ("touches axis", "touches or crosses the axis"),
    ("open south", "open: its south pole"),
    ("open north", "open: its north pole"),
    ("nan", "non-finite"),
    ("poles meet", "crosses itself"),
    ("too short", "at least 3"),
])
def test_bad_curves_are_named(case, needle):
    r, z = sphere()
    r, z = r.copy(), z.copy()
    if case == "deep cup":
        r, z = cup(2.5)
    elif case == "negative r":
        r[100] = -0.2
    elif case == "touches axis":
        r[100] = 0.0
    elif case == "open south":
        r[0] = 0.1
    elif case == "open north":
        r[-1] = 0.1
    elif case == "nan":
        z[50] = np.nan
    elif case == "poles meet":  # z(0) = z(1): the two poles are the same point
        r, z = np.sin(np.pi * S), 0.5 * np.sin(3 * np.pi * S)
        r[[0, -1]] = 0.0
    elif case == "too short":
        r, z = r[:2], z[:2]
    msg = problem(r, z)
    assert msg is not None and needle in msg, msg


def test_mean_curvature_converges_at_second_order():
    """Ellipse (semi-axes 0.8, 1.4) in a warped parameter theta = pi (s + 0.08 sin 2 pi s);
    exact k1 = AB / a^3, k2 = B / (A a), a^2 = A^2 cos^2 + B^2 sin^2."""
    A, B = 0.8, 1.4
    errs = []
    for m in (101, 201, 401):
        s = np.linspace(0, 1, m)
        th = np.pi * (s + 0.08 * np.sin(2 * np.pi * s))
        r, z = A * np.sin(th), -B * np.cos(th)
        r[[0, -1]] = 0.0
        a = np.sqrt(A**2 * np.cos(th) ** 2 + B**2 * np.sin(th) ** 2)
        H = A * B / a**3 + B / (A * a)
        e = np.abs(mean_curvature(r, z) - H)
        errs.append((e[1:-1].max(), e[[0, -1]].max()))
    errs = np.array(errs)
    order = np.log2(errs[:-1] / errs[1:])
    assert np.all(order > 1.9), order
    r, z = sphere(R=2.0)
    assert np.abs(mean_curvature(r, z) - 1.0).max() < 1e-3  # H = 2 / R
