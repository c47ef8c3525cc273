"""The ``vesicle`` command line.

Every solver exposes the same function, ``equilibrium(reduced_volume, c0, branch, elements,
degree)``, returning a result with ``to_dict()``; this module only parses flags, dispatches by
``--solver`` and turns failures into exit codes:

* 0  converged result printed;
* 1  the solver ran but did not converge (the result is printed with ``converged: false``);
* 2  impossible input (a one-line message on stderr, no traceback);
* 130 interrupted (Ctrl-C, or SIGTERM during ``vesicle relax``, which first writes a checkpoint
  and the partial outputs; continue with ``--resume``).

``vesicle relax`` exits 0 when the run finished, 1 when it stalled or failed (the summary says
why; the last good state is on disk), 2 on bad input.

Solvers signal impossible input by raising ``ValueError`` with a one-line message.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import sys

#: solver name -> module providing ``equilibrium``
SOLVERS = {
    "spline": "spline_ref.statics",
    "fem": "membrane_fem.statics",
    "reference": "verification.reference",
}

BRANCHES = ("prolate", "oblate", "stomatocyte", "pear")


class UsageError(Exception):
    """Bad input detected by the command line itself (exit status 2)."""


def _json_default(obj):
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite_or_null(d: dict) -> dict:
    """Strict JSON has no NaN or infinity: such values (e.g. an undetermined multiplier) -> null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _load_solver(name: str):
    if name not in SOLVERS:
        raise UsageError(f"unknown solver {name!r}; choose one of {', '.join(SOLVERS)}")
    try:
        module = importlib.import_module(SOLVERS[name])
    except ImportError as exc:
        raise UsageError(f"solver {name!r} is not available in this installation ({exc})") from None
    if not hasattr(module, "equilibrium"):
        raise UsageError(f"solver {name!r} does not provide equilibrium shapes yet")
    return module


def _format_table(d: dict) -> str:
    keys = ("solver", "branch", "reduced_volume", "c0", "energy", "tension", "pressure",
            "area", "volume", "elements", "degree", "iterations", "kkt_residual", "seconds",
            "converged")
    lines = []
    for k in keys:
        if k in d:
            v = d[k]
            if isinstance(v, float):
                v = f"{v:.12g}"
            lines.append(f"{k:>15s}: {v}")
    return "\n".join(lines)


def _resolution(args, **kwargs) -> dict:
    """kwargs plus --elements and --degree when given (else the solver's defaults)."""
    for key in ("elements", "degree"):
        if getattr(args, key) is not None:
            kwargs[key] = getattr(args, key)
    return kwargs


def _call(fun, kwargs):
    """Call a solver; its ValueError (impossible input) becomes a one-line usage error."""
    try:
        return fun(**kwargs)
    except ValueError as exc:
        raise UsageError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None


def cmd_equilibrium(args) -> int:
    v = args.reduced_volume
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise UsageError(f"--reduced-volume must lie in (0, 1], got {v}")
    if not math.isfinite(args.c0):
        raise UsageError(f"--c0 must be finite, got {args.c0}")
    module = _load_solver(args.solver)
    kwargs = _resolution(args, reduced_volume=v, c0=args.c0, branch=args.branch)
    d = _call(module.equilibrium, kwargs).to_dict()
    if args.json:
        print(json.dumps(_finite_or_null(d), default=_json_default, allow_nan=False))
    else:
        print(_format_table(d))
        if not d.get("converged", False):
            print("NOT CONVERGED: the numbers above are not an equilibrium", file=sys.stderr)
    return 0 if d.get("converged", False) else 1


def cmd_phase_diagram(args) -> int:
    try:
        module = importlib.import_module("verification.phase_diagram")
    except ImportError as exc:
        raise UsageError(f"the phase diagram is not available in this installation ({exc})") from None
    return int(module.main(out=args.out, as_json=args.json) or 0)


def cmd_modes(args) -> int:
    if args.solver not in ("spline", "fem"):
        raise UsageError(f"--solver must be spline or fem for modes, got {args.solver!r}")
    modname = "spline_ref.dynamics" if args.solver == "spline" else "membrane_fem.dynamics"
    try:
        module = importlib.import_module(modname)
    except ImportError as exc:
        raise UsageError(f"linearised modes are not available for {args.solver} ({exc})") from None
    dissipation = [d.strip() for d in args.dissipation.split(",") if d.strip()]
    if args.lmax < 2:
        raise UsageError(f"--lmax must be >= 2, got {args.lmax}")
    if not math.isfinite(args.tension):
        raise UsageError(f"--tension must be finite, got {args.tension}")
    kwargs = _resolution(args, dissipation=dissipation, tension=args.tension, lmax=args.lmax)
    if args.scene is not None:
        kwargs["scene"] = args.scene
    d = _call(module.modes, kwargs)
    if args.json:
        print(json.dumps(d, default=_json_default, allow_nan=False))
    else:
        for l, rate in d["rates"].items():
            print(f"l = {l:>2s}: rate {rate:.12g}")
    return 0


def cmd_relax(args) -> int:
    modname = {"spline": "spline_ref.relaxation", "fem": "membrane_fem.relaxation"}.get(args.solver)
    if modname is None:
        raise UsageError(f"--solver must be spline or fem for relax, got {args.solver!r}")
    try:
        module = importlib.import_module(modname)
    except ImportError as exc:
        raise UsageError(f"relaxation is not available for {args.solver} ({exc})") from None
    for flag, value in (("--checkpoint-steps", args.checkpoint_steps),
                        ("--checkpoint-seconds", args.checkpoint_seconds)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f"{flag} must be positive, got {value}")
    if args.slip and args.solver != "spline":
        raise UsageError("--slip is a spline option (spline_ref.relaxation.SlavedSlip); the FEM "
                         "chooses its slaved slip with its tension space")
    from vesicle_common import driver

    opts = {"resume": args.resume, "surfaces": not args.no_surfaces}
    if args.checkpoint_steps is not None:
        opts["checkpoint_steps"] = args.checkpoint_steps
    if args.checkpoint_seconds is not None:
        opts["checkpoint_seconds"] = args.checkpoint_seconds
    with driver.options(**opts), _term_as_interrupt():
        summary = _call(module.run, dict(scene=args.scene, out=args.out,
                                         quiet=args.quiet or args.json,
                                         **({"slip": True} if args.slip else {})))
    if args.json:
        print(json.dumps(_finite_or_null(summary), default=_json_default, allow_nan=False))
    return 0 if summary.get("status") == "finished" else 1


class _term_as_interrupt:
    """SIGTERM (a batch system's "stop") is handled like Ctrl-C during a run: the driver writes
    its checkpoint and the partial outputs, and the command exits 130."""

    def __enter__(self):
        import signal
        import threading

        self.old = None
        if threading.current_thread() is threading.main_thread():
            def handler(signum, frame):
                raise KeyboardInterrupt

            self.old = signal.signal(signal.SIGTERM, handler)
        return self

    def __exit__(self, *exc):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGTERM, self.old)
        return False


def cmd_scenes(args) -> int:
    from vesicle_common import scenes

    rows = []
    for name in scenes.shipped():
        try:
            sc = scenes.load(name)
            rows.append({"name": name, "description": sc.description,
                         "dissipation": list(sc.physics.dissipation),
                         "initial": sc.initial.shape})
        except ValueError as exc:  # a broken shipped file: list it, say why
            rows.append({"name": name, "description": f"(invalid scene: {exc})",
                         "dissipation": [], "initial": None})
    if args.json:
        print(json.dumps(rows))
    else:
        width = max([len(r["name"]) for r in rows] + [4])
        for r in rows:
            print(f"{r['name']:<{width}s}  {r['description']}")
    return 0


def cmd_render(args) -> int:
    from verification import render

    try:
        times = [float(t) for t in args.times.split(",") if t.strip()] if args.times else None
    except ValueError:
        raise UsageError(f"--times must be a comma list of times in seconds, "
                         f"got {args.times!r}") from None
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    try:
        made = render.render_run(args.run_dir, field=args.field, out=args.out, times=times,
                                 frames=args.frames, movie=not args.no_movie)
    except (ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    if args.json:
        print(json.dumps(made))
    else:
        for key in ("frames", "movie", "plots"):
            val = made.get(key)
            if isinstance(val, list):
                print(f"{key}: {len(val)} file(s) in {made['out']}")
            elif val:
                print(f"{key}: {val}")
        if made.get("movie_note"):
            print(made["movie_note"])
    return 0


def cmd_verify(args) -> int:
    from verification import report

    return int(report.main_from_args(args) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vesicle",
        description="Equilibrium shapes and relaxation dynamics of axisymmetric vesicles.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    q = sub.add_parser("equilibrium", help="compute one equilibrium shape")
    q.add_argument("--solver", default="spline", help=f"one of {', '.join(SOLVERS)} (default spline)")
    q.add_argument("--branch", default="prolate", help=f"one of {', '.join(BRANCHES)}")
    q.add_argument("--reduced-volume", "-v", type=float, required=True, help="v in (0, 1]")
    q.add_argument("--c0", type=float, default=0.0, help="reduced spontaneous curvature C0 R0")
    q.add_argument("--elements", type=int, default=None, help="number of elements (solver default)")
    q.add_argument("--degree", type=int, default=None, help="polynomial degree (spline solver, >= 3)")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.set_defaults(func=cmd_equilibrium)

    d = sub.add_parser("phase-diagram", help="reference phase diagram at c0 = 0")
    d.add_argument("--out", default="phase-diagram", help="output directory")
    d.add_argument("--json", action="store_true", help="print the summary as JSON")
    d.set_defaults(func=cmd_phase_diagram)

    m = sub.add_parser("modes", help="linearised relaxation rates of a sphere's shape modes")
    m.add_argument("--solver", default="spline", help="spline or fem")
    m.add_argument("--dissipation", default="l2", help="comma list of l2, membrane, stokes")
    m.add_argument("--tension", type=float, default=0.0, help="sigma in kappa / R0^2")
    m.add_argument("--lmax", type=int, default=8, help="largest mode number l")
    m.add_argument("--elements", type=int, default=None)
    m.add_argument("--degree", type=int, default=None)
    m.add_argument("--scene", default=None, help="scene TOML for the material constants")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_modes)

    x = sub.add_parser("relax", help="relax a scene (TOML file or shipped scene name)")
    x.add_argument("scene", help="path to a scene TOML file, or the name of a shipped scene")
    x.add_argument("--solver", default="spline", help="spline or fem")
    x.add_argument("--out", default=None, help="output directory (default: runs/NAME)")
    x.add_argument("--quiet", action="store_true", help="no progress line")
    x.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    x.add_argument("--resume", action="store_true",
                   help="continue the run in --out DIR (default runs/NAME) from its checkpoint.npz")
    x.add_argument("--checkpoint-steps", type=int, default=None,
                   help="checkpoint every N accepted steps (default 200)")
    x.add_argument("--checkpoint-seconds", type=float, default=None,
                   help="checkpoint every S seconds of wall time (default 30)")
    x.add_argument("--no-surfaces", action="store_true", help="do not write the VTU series")
    x.add_argument("--slip", action="store_true",
                   help="spline: a slaved parametrisation in place of the scene's mesh motion "
                        "(with the tension on every span under local inextensibility; the L2 "
                        "flow with a stiff artificial tangential friction)")
    x.set_defaults(func=cmd_relax)

    s = sub.add_parser("scenes", help="list the shipped scenes with their descriptions")
    s.add_argument("--json", action="store_true", help="print a JSON list")
    s.set_defaults(func=cmd_scenes)

    g = sub.add_parser("render", help="PNG frames (pyvista, off screen), a movie and plots of a run")
    g.add_argument("run_dir", help="output folder of vesicle relax")
    g.add_argument("--field", default="H", help="point field to colour by (default H; 'none')")
    g.add_argument("--out", default=None, help="folder for the pictures (default RUN_DIR/render)")
    g.add_argument("--times", default=None,
                   help="comma list of times (s) for the meridian plot (default: 6 spread out)")
    g.add_argument("--frames", type=int, default=None,
                   help="at most this many frames, evenly spread (default 60)")
    g.add_argument("--no-movie", action="store_true", help="no movie even if imageio-ffmpeg is there")
    g.add_argument("--json", action="store_true", help="print the list of files as JSON")
    g.set_defaults(func=cmd_render)

    r = sub.add_parser("verify", help="the verification run (the package's main job)")
    from verification import report  # the report owns its options

    report.add_arguments(r)
    r.set_defaults(func=cmd_verify)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        from threadpoolctl import threadpool_limits

        # the solvers' dense systems are small: one BLAS thread is much faster on 2 cores
        with threadpool_limits(limits=1, user_api="blas"):
            return args.func(args)
    except UsageError as exc:
        print(f"vesicle: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vesicle: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
