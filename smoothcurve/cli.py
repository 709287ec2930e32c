"""The command line: ``smoothcurve plan``, ``smoothcurve statics`` and ``smoothcurve calibrate``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ._cache import enable_compilation_cache


def _calibrated_area(path):
    """The piston area [m^2] of a calibration file, or None without one."""
    if path is None:
        return None
    from .actuators import load_calibration

    return float(load_calibration(path).value("area"))


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _cmd_plan(args) -> int:
    import jax

    from ._config import ConfigError, example_path, load_problem, pressure_to_pa
    from ._planning import plan

    path = example_path() if args.example else args.problem
    if path is None:
        _progress("error: give a PROBLEM.toml or --example")
        return 2
    try:
        area = _calibrated_area(args.calibration)
        problem, settings = load_problem(path, area=area)
    except (ConfigError, ValueError, OSError) as err:
        _progress(f"error: {err}")
        return 2
    starts = args.starts if args.starts is not None else settings["starts"]
    seed = args.seed if args.seed is not None else settings["seed"]
    if starts < 1:
        _progress(f"error: --starts must be >= 1, got {starts}")
        return 2
    cache = enable_compilation_cache()
    contact = not args.no_contact
    _progress(
        f"planning {path}: {starts} starts, seed {seed}, contact "
        f"{'on' if contact else 'off'} (first run compiles; cache in {cache})"
    )
    result = plan(problem, jax.random.key(seed), starts, contact=contact)
    print(result.summary())
    out = result.to_dict()
    if area is not None:
        units = settings["units"]
        p1, p2 = (float(f) / area / pressure_to_pa(1.0, units) for f in result.forces)
        print(
            f"pressures: P1 = {p1:.4f} {units}, P2 = {p2:.4f} {units} (piston area {area:.4g} m^2)"
        )
        out["pressures"] = {"P1": p1, "P2": p2, "units": units}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
        _progress(f"wrote {args.json}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .plotting import plot_plan, plot_starts

        fig, axes = plt.subplots(1, 2, figsize=(10, 5))
        plot_plan(result, axes[0])
        plot_starts(result, axes[1])
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        _progress(f"wrote {args.plot}")
    return _plan_exit_code(result.status.name)


def _plan_exit_code(status: str) -> int:
    """0 solved (and verified), 3 solved in the model but not held by the statics, 1 otherwise."""
    return {"SOLVED": 0, "VERIFICATION_FAILED": 3}.get(status, 1)


def _cmd_statics(args) -> int:
    from ._config import pressure_to_pa
    from ._statics import statics_command

    if (args.forces is None) == (args.pressures is None):
        _progress("error: give exactly one of --forces N_A1 N_A2 and --pressures P1 P2")
        return 2
    try:
        args.area = _calibrated_area(args.calibration)
    except (ValueError, OSError) as err:
        _progress(f"error: {err}")
        return 2
    if args.pressures is not None:
        area = args.area
        if area is None:
            _progress("error: --pressures needs --calibration FILE (smoothcurve calibrate)")
            return 2
        args.forces = [area * pressure_to_pa(p, args.units) for p in args.pressures]
        _progress(f"pressures {args.pressures} {args.units} -> forces {args.forces} N")
    enable_compilation_cache()
    return statics_command(args)


def _cmd_calibrate(args) -> int:
    from .actuators import calibrate_command

    return calibrate_command(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="smoothcurve", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "plan",
        help="plan forces, contacts and shape for a target pose",
        epilog="exit codes: 0 solved (and held by the forward statics), 1 not reached, 2 bad "
        "input, 3 solved in the model but not held by the forward statics (verification_failed)",
    )
    p.add_argument("problem", nargs="?", help="problem file (TOML)")
    p.add_argument("--example", action="store_true", help="use the built-in example problem")
    p.add_argument("--starts", type=int, help="number of random starts (default 64)")
    p.add_argument("--seed", type=int, help="PRNG seed of the starts (default 0)")
    p.add_argument("--no-contact", action="store_true", help="fix all contact forces at zero")
    p.add_argument("--json", metavar="OUT.json", help="write the result as JSON")
    p.add_argument("--plot", metavar="OUT.png", help="draw the plan and the spread of starts")
    p.add_argument("--calibration", metavar="FILE", help="module calibration (JSON) for pressures")
    p.set_defaults(func=_cmd_plan)
    s = sub.add_parser("statics", help="equilibrium of given actuator forces among the obstacles")
    s.add_argument("problem", help="problem file (TOML); [target] is optional")
    s.add_argument("--forces", type=float, nargs=2, metavar=("N_A1", "N_A2"), help="in N")
    s.add_argument(
        "--pressures",
        type=float,
        nargs=2,
        metavar=("P1", "P2"),
        help="actuator pressures, with --calibration",
    )
    s.add_argument(
        "--units",
        default="psi",
        choices=["psi", "kPa", "Pa"],
        help="units of --pressures (default psi)",
    )
    s.add_argument("--calibration", metavar="FILE", help="module calibration (JSON)")
    s.add_argument("--json", metavar="OUT.json", help="write the result as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="draw the equilibrium")
    s.set_defaults(func=_cmd_statics)
    c = sub.add_parser("calibrate", help="fit actuator and module parameters from bench CSVs")
    c.add_argument("data_dir", metavar="DATA_DIR", help="folder with the calibration CSV files")
    c.add_argument("--json", metavar="OUT.json", help="write the calibration as JSON")
    c.add_argument("--plot", metavar="OUT.png", help="draw data against the fits")
    c.set_defaults(func=_cmd_calibrate)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
