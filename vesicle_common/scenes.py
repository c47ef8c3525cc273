"""Scenes: a relaxation run stated as data (TOML file -> frozen :class:`Scene`).

A scene file (issue 5, item 6; every table and key optional, defaults below)::

    name = "stomatocyte-membrane"        # default: the file's stem
    description = "one line for `vesicle scenes`"   # optional
    [initial]
    shape = "equilibrium"                # sphere | ellipsoid | mode | equilibrium  (default sphere)
    aspect = 1.5                         # ellipsoid only: z semi-axis / r semi-axis   (required)
    l = 2                                # mode only: sphere + amplitude P_l(cos theta) (required)
    amplitude = 0.01                     # mode only (the curve must not cross itself) (required)
    branch = "stomatocyte"               # equilibrium only: prolate|oblate|stomatocyte|pear (req.)
    reduced_volume = 0.59                # equilibrium only, in (0, 1]                  (required)
    c0 = 0.0                             # equilibrium only: c0 BEFORE the quench       (0)
    [material]                           # SI units
    kappa = 1e-19                        # J
    membrane_viscosity = 5e-9            # N s / m   (mu)
    bulk_viscosity = 1e-3                # Pa s      (mu_b)
    l2_friction = 1e3                    # Pa s / m  (mu_hat)
    radius = 1e-6                        # R0, m
    [physics]
    dissipation = ["membrane"]           # any of "l2", "membrane", "stokes" (bulk fluid)
    constrain_volume = true
    c0 = 0.0                             # reduced spontaneous curvature after the quench
    [discretization]
    elements = 48
    degree = 4                           # >= 3
    mesh = "material"                    # or "normal" | "adaptive" (ALE; extension)
    [integrator]
    method = "bdf2"                      # euler|rk4|rk23|rk45|cash-karp|dop853|bdf2|radau
    rtol = 1e-6
    atol = 1e-9                          # absolute tolerance on reduced control points (extension)
    step = 0.0                           # seconds; the fixed step of euler / rk4 (extension)
    until = "equilibrium"                # or a time in seconds
    energy_tol = 1e-8                    # "equilibrium": relative energy change per output interval
    max_steps = 200000                   # (extension)
    max_wall = 600                       # wall-clock limit of the run, s (extension)
    [output]
    every = 0.01                         # seconds of simulated time

The default method is ``bdf2``; ``radau`` (Radau IIA, order 5) is usually cheaper at tight
tolerances.
Unknown keys and wrong types raise ValueError naming the key, e.g.
``scene key [material] kapa is unknown``, ``[material] kappa must be a positive number, got -1``.
Integers are accepted where a float is expected; booleans are never numbers.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

SHAPES = ("sphere", "ellipsoid", "mode", "equilibrium")
BRANCHES = ("prolate", "oblate", "stomatocyte", "pear")
DISSIPATIONS = ("l2", "membrane", "stokes")
#: mesh motions of [discretization] mesh
MESHES = ("material", "normal", "adaptive")
#: integrator names a scene may ask for (see :mod:`vesicle_common.integrators`)
METHODS = ("euler", "rk4", "rk23", "rk45", "cash-karp", "dop853", "bdf2", "radau")
FIXED_STEP = ("euler", "rk4")


@dataclass(frozen=True)
class Initial:
    shape: str = "sphere"
    aspect: float | None = None
    l: int | None = None
    amplitude: float | None = None
    branch: str | None = None
    reduced_volume: float | None = None
    c0: float = 0.0


@dataclass(frozen=True)
class Material:
    """SI: kappa J, membrane_viscosity N s/m, bulk_viscosity Pa s, l2_friction Pa s/m, radius m."""

    kappa: float = 1e-19
    membrane_viscosity: float = 5e-9
    bulk_viscosity: float = 1e-3
    l2_friction: float = 1e3
    radius: float = 1e-6


@dataclass(frozen=True)
class Physics:
    dissipation: tuple = ("membrane",)
    constrain_volume: bool = True
    c0: float = 0.0


@dataclass(frozen=True)
class Discretization:
    elements: int = 48
    degree: int = 4
    #: "material": control points move with the physical velocity; "normal": ALE, they move
    #: with its normal part only; "adaptive": ALE, they follow the material and slide back
    #: toward the initial mesh's distribution (spline_ref.relaxation.mesh_velocity)
    mesh: str = "material"


@dataclass(frozen=True)
class IntegratorSpec:
    method: str = "bdf2"
    rtol: float = 1e-6
    atol: float = 1e-9
    step: float | None = None
    until: object = "equilibrium"  # "equilibrium" or seconds (float)
    energy_tol: float = 1e-8
    max_steps: int = 200_000
    max_wall: float = 600.0


@dataclass(frozen=True)
class Output:
    every: float = 0.01


@dataclass(frozen=True)
class Scene:
    name: str = "scene"
    description: str = ""
    initial: Initial = field(default_factory=Initial)
    material: Material = field(default_factory=Material)
    physics: Physics = field(default_factory=Physics)
    discretization: Discretization = field(default_factory=Discretization)
    integrator: IntegratorSpec = field(default_factory=IntegratorSpec)
    output: Output = field(default_factory=Output)

    def viscous_time(self) -> float:
        """Time unit, s: mu R0^2 / kappa if membrane viscosity is declared, else
        mu_b R0^3 / kappa if the bulk fluid is, else mu_hat R0^4 / kappa (L2 alone)."""
        m = self.material
        if "membrane" in self.physics.dissipation:
            return m.membrane_viscosity * m.radius**2 / m.kappa
        if "stokes" in self.physics.dissipation:
            return m.bulk_viscosity * m.radius**3 / m.kappa
        return m.l2_friction * m.radius**4 / m.kappa

    def time_unit(self) -> str:
        """The formula of :meth:`viscous_time`."""
        if "membrane" in self.physics.dissipation:
            return "mu R0^2 / kappa"
        if "stokes" in self.physics.dissipation:
            return "mu_b R0^3 / kappa"
        return "mu_hat R0^4 / kappa"


# --------------------------------------------------------------------------- type checks
def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _number(where, x):
    if not _is_number(x):
        raise ValueError(f"{where} must be a finite number, got {x!r}")
    return float(x)


def _positive(where, x):
    if not _is_number(x) or x <= 0:
        raise ValueError(f"{where} must be a positive number, got {x!r}")
    return float(x)


def _integer(where, x, minimum):
    if isinstance(x, bool) or not isinstance(x, int) or x < minimum:
        raise ValueError(f"{where} must be an integer >= {minimum}, got {x!r}")
    return int(x)


def _choice(where, x, options):
    if not isinstance(x, str) or x not in options:
        raise ValueError(f"{where} must be one of {', '.join(options)}, got {x!r}")
    return x


def _table(data, key):
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise ValueError(f"scene key {key} must be a table [{key}], got {t!r}")
    return t


def _unknown(table_name, table, allowed):
    for k in table:
        if k not in allowed:
            where = f"[{table_name}] {k}" if table_name else k
            raise ValueError(f"scene key {where} is unknown (allowed: {', '.join(allowed)})")


_PER_SHAPE = {"sphere": (), "ellipsoid": ("aspect",), "mode": ("l", "amplitude"),
              "equilibrium": ("branch", "reduced_volume", "c0")}


def _initial(t) -> Initial:
    _unknown("initial", t, ("shape", "aspect", "l", "amplitude", "branch", "reduced_volume",
                            "c0"))
    shape = _choice("[initial] shape", t.get("shape", "sphere"), SHAPES)
    used = _PER_SHAPE[shape]
    for k in t:
        if k != "shape" and k not in used:
            raise ValueError(f"scene key [initial] {k} is not used by shape = {shape!r}")
    for k in used:
        if k not in t and k != "c0":
            raise ValueError(f"[initial] {k} is required for shape = {shape!r}")
    kw = {"shape": shape}
    if shape == "ellipsoid":
        kw["aspect"] = _positive("[initial] aspect", t["aspect"])
    elif shape == "mode":
        kw["l"] = _integer("[initial] l", t["l"], 2)
        # no range here: an amplitude so large that the curve crosses the axis or itself is
        # refused by the driver, from the curve itself (vesicle_common.curves)
        kw["amplitude"] = _number("[initial] amplitude", t["amplitude"])
    elif shape == "equilibrium":
        kw["branch"] = _choice("[initial] branch", t["branch"], BRANCHES)
        v = t["reduced_volume"]
        if not _is_number(v) or not 0 < v <= 1:
            raise ValueError(f"[initial] reduced_volume must lie in (0, 1], got {v!r}")
        kw["reduced_volume"] = float(v)
        kw["c0"] = _number("[initial] c0", t.get("c0", 0.0))
    return Initial(**kw)


def _material(t) -> Material:
    names = [f.name for f in fields(Material)]
    _unknown("material", t, names)
    return Material(**{k: _positive(f"[material] {k}", t[k]) for k in names if k in t})


def _physics(t) -> Physics:
    _unknown("physics", t, ("dissipation", "constrain_volume", "c0"))
    kw = {}
    if "dissipation" in t:
        d = t["dissipation"]
        if isinstance(d, str):
            d = [d]
        if not isinstance(d, list) or not d:
            raise ValueError(f"[physics] dissipation must be a non-empty list of "
                             f"{', '.join(DISSIPATIONS)}, got {t['dissipation']!r}")
        for x in d:
            _choice("[physics] dissipation entries", x, DISSIPATIONS)
        if len(set(d)) != len(d):
            raise ValueError(f"[physics] dissipation lists an entry twice: {d!r}")
        kw["dissipation"] = tuple(d)
    if "constrain_volume" in t:
        if not isinstance(t["constrain_volume"], bool):
            raise ValueError(f"[physics] constrain_volume must be true or false, "
                             f"got {t['constrain_volume']!r}")
        kw["constrain_volume"] = t["constrain_volume"]
    if "c0" in t:
        kw["c0"] = _number("[physics] c0", t["c0"])
    if "stokes" in kw.get("dissipation", ()) and kw.get("constrain_volume") is False:
        raise ValueError("[physics] constrain_volume = false contradicts the stokes dissipation: "
                         "an impermeable membrane in an incompressible fluid keeps its volume")
    return Physics(**kw)


def _discretization(t) -> Discretization:
    _unknown("discretization", t, ("elements", "degree", "mesh"))
    kw = {}
    if "mesh" in t:
        kw["mesh"] = _choice("[discretization] mesh", t["mesh"], MESHES)
    if "elements" in t:
        kw["elements"] = _integer("[discretization] elements", t["elements"], 4)
    if "degree" in t:
        kw["degree"] = _integer("[discretization] degree", t["degree"], 3)
    return Discretization(**kw)


def _integrator(t) -> IntegratorSpec:
    _unknown("integrator", t, ("method", "rtol", "atol", "step", "until", "energy_tol",
                               "max_steps", "max_wall"))
    kw = {}
    if "method" in t:
        kw["method"] = _choice("[integrator] method", t["method"], METHODS)
    for k in ("rtol", "atol", "energy_tol", "max_wall"):
        if k in t:
            kw[k] = _positive(f"[integrator] {k}", t[k])
    if kw.get("rtol", 0) >= 1:
        raise ValueError(f"[integrator] rtol must be < 1, got {kw['rtol']}")
    if "step" in t:
        kw["step"] = _positive("[integrator] step", t["step"])
    if "max_steps" in t:
        kw["max_steps"] = _integer("[integrator] max_steps", t["max_steps"], 1)
    if "until" in t:
        u = t["until"]
        if u != "equilibrium" and (not _is_number(u) or u <= 0):
            raise ValueError(f'[integrator] until must be "equilibrium" or a positive time in '
                             f"seconds, got {u!r}")
        kw["until"] = u if u == "equilibrium" else float(u)
    method = kw.get("method", IntegratorSpec.method)
    if method in FIXED_STEP and "step" not in kw:
        raise ValueError(f"[integrator] step (seconds) is required for the fixed-step method "
                         f"{method}")
    return IntegratorSpec(**kw)


def _output(t) -> Output:
    _unknown("output", t, ("every",))
    return Output(**({"every": _positive("[output] every", t["every"])} if "every" in t else {}))


TABLES = ("initial", "material", "physics", "discretization", "integrator", "output")


def from_dict(data: dict, default_name: str = "scene") -> Scene:
    """Scene from a parsed TOML dictionary (ValueError naming the offending key)."""
    _unknown("", data, ("name", "description") + TABLES)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        raise ValueError(f"scene key name must be a non-empty string without slashes, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"scene key description must be a string, got {description!r}")
    scene = Scene(name=name, description=description,
                  initial=_initial(_table(data, "initial")),
                  material=_material(_table(data, "material")),
                  physics=_physics(_table(data, "physics")),
                  discretization=_discretization(_table(data, "discretization")),
                  integrator=_integrator(_table(data, "integrator")),
                  output=_output(_table(data, "output")))
    if scene.initial.shape == "mode" and scene.discretization.elements < 2 * scene.initial.l:
        raise ValueError(f"[discretization] elements must be >= 2 l = {2 * scene.initial.l} "
                         f"for mode l = {scene.initial.l}")
    return scene


def loads(text: str, default_name: str = "scene") -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scene is not valid TOML: {exc}") from None
    return from_dict(data, default_name)


def _scene_dir():
    """The package data folder ``vesicle_common/scene_files`` (importlib.resources; falls back to the
    module's directory when the package is imported as a namespace, as an editable install from
    another working directory may do)."""
    from importlib.resources import files

    try:
        return files(__package__).joinpath("scene_files")
    except (TypeError, NotADirectoryError, FileNotFoundError):
        return Path(__file__).with_name("scene_files")


def shipped() -> list[str]:
    """Names of the scenes shipped in ``vesicle_common/scene_files``."""
    folder = _scene_dir()
    if not folder.is_dir():
        return []
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load(scene) -> Scene:
    """A Scene from a Scene (returned as is), a path to a TOML file, or a shipped scene name."""
    if isinstance(scene, Scene):
        return scene
    path = Path(scene)
    if path.is_dir():
        raise ValueError(f"scene {scene!r} is a folder, not a TOML file")
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else \
                type(exc).__name__
            raise ValueError(f"scene file {str(path)!r} cannot be read: {reason}") from None
        return loads(text, default_name=path.stem)
    name = str(scene)[:-5] if str(scene).endswith(".toml") else str(scene)
    res = _scene_dir().joinpath(name + ".toml")
    if "/" not in name and res.is_file():
        return loads(res.read_text(), default_name=name)
    raise ValueError(f"scene {scene!r} is neither a TOML file nor a shipped scene "
                     f"({', '.join(shipped()) or 'none shipped'})")
