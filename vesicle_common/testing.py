"""Scene texts and a toy model shared by the test suites (in the spirit of ``numpy.testing``)."""
from __future__ import annotations

#: a sphere plus amplitude P_2 in SI units, volume free; format keys: name, diss (one
#: dissipation), amp, n (elements), mesh (a ``mesh = ...`` line or nothing), until and every (s)
MODE_SCENE = """
name = "{name}"
[initial]
shape = "mode"
l = 2
amplitude = {amp}
[material]
kappa = 1e-19
membrane_viscosity = 5e-9
l2_friction = 1e3
radius = 1e-6
[physics]
dissipation = ["{diss}"]
constrain_volume = false
[discretization]
elements = {n}
{mesh}[integrator]
method = "radau"
rtol = 1e-8
atol = 1e-11
until = {until}
[output]
every = {every}
"""


def mode_scene(diss: str, until: float, every: float, amp: float, n: int,
               name: str | None = None, mesh: str | None = None) -> str:
    """:data:`MODE_SCENE` filled in (default name ``mode-<diss>``; ``mesh`` the
    ``[discretization] mesh``, default the scene default)."""
    return MODE_SCENE.format(name=name or f"mode-{diss}", diss=diss, until=until, every=every,
                             amp=amp, n=n, mesh="" if mesh is None else f'mesh = "{mesh}"\n')


def central_differences(fun, y, step: float = 1e-6):
    """(m, n) Jacobian of ``fun`` (n,) -> (m,) at y by central differences, the step
    ``step`` max(1, |y_j|) in coordinate j: the reference the model Jacobians are tested
    against."""
    import numpy as np

    y = np.asarray(y, dtype=float)
    J = np.empty((np.asarray(fun(y)).size, y.size))
    for j in range(y.size):
        d = step * max(1.0, abs(y[j]))
        yp, ym = y.copy(), y.copy()
        yp[j] += d
        ym[j] -= d
        J[:, j] = (fun(yp) - fun(ym)) / (2 * d)
    return J


def relative_difference(A, B) -> float:
    """|A - B| / |B| (Frobenius)."""
    import numpy as np

    return float(np.linalg.norm(A - B) / np.linalg.norm(B))


class EllipseToy:
    """The geometry of the driver tests' toy models: y = (A, B, ...), the meridian of the
    ellipse r = A sin(theta), z = -B cos(theta), at rest at A = B = 1. Subclasses give
    ``y0``, ``velocity`` and ``observe`` (the driver's model interface,
    :mod:`vesicle_common.driver`)."""

    solver = "toy"
    resolution = {"elements": 0}
    info = {}

    def project(self, y):
        return y, (0.0, float("nan"))

    def stationarity_residual(self, y):
        import numpy as np

        return float(np.hypot(y[0] - 1, y[1] - 1))

    def classify(self, y):
        return "prolate" if y[1] > y[0] else "oblate"

    def meridian(self, y, m):
        import numpy as np

        th = np.linspace(0, np.pi, m)
        return y[0] * np.sin(th), -y[1] * np.cos(th)

    def arrays(self):
        return {}


def stiff_linear_system():
    """The stiff test flow of the integrator tests: y' = -M (y - g(t)) + g'(t) with
    M = Q diag(1, 1e3, 1e6) Q^T (Q a fixed random rotation), g(t) = (cos t, sin 2t, 1 + t).
    Returns (M, Q, lam, g, dg); the solution is y = g + Q e^(-lam t) Q^T (y0 - g(0))."""
    import numpy as np

    Q = np.linalg.qr(np.random.default_rng(0).standard_normal((3, 3)))[0]
    lam = np.array([1.0, 1e3, 1e6])
    M = Q @ np.diag(lam) @ Q.T

    def g(t):
        return np.array([np.cos(t), np.sin(2 * t), 1 + t])

    def dg(t):
        return np.array([-np.sin(t), 2 * np.cos(2 * t), 1.0])

    return M, Q, lam, g, dg


def stiff_linear_flow(y0):
    """(f(t, y), exact(t)) of :func:`stiff_linear_system` started at ``y0``."""
    import numpy as np

    M, Q, lam, g, dg = stiff_linear_system()
    y0 = np.asarray(y0, dtype=float)

    def f(t, y):
        return -M @ (y - g(t)) + dg(t)

    def exact(t):
        return g(t) + Q @ (np.exp(-lam * t) * (Q.T @ (y0 - g(0.0))))

    return f, exact
