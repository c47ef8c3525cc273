"""Scene texts shared by the test suites of both solvers (in the spirit of ``numpy.testing``)."""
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
