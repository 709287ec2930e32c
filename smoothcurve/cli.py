"""The command line: ``smoothcurve plan``, ``trajectory``, ``statics``, ``calibrate``, ``batch``,
``replan``, ``merge`` and ``warmup``.

Every command checks its inputs (files readable and decodable, the problem itself) and its
outputs (writable paths in existing folders) before it compiles anything; a failure exits with
code 2 and one line on stderr that names what to fix. Outputs are written atomically (a
temporary file in the same folder, then renamed), so Ctrl-C (exit 130) or SIGTERM (exit 143)
leaves no partial file (``batch`` and ``replan`` write a line at a time, each line complete).
No traceback reaches the user; set SMOOTHCURVE_DEBUG=1 to see one.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import signal
import sys
import threading
import time

from ._core.names import MODELS, Model, model_for, one_line
from .io.files import EXAMPLES, FileError, check_writable, save_figure, write_text

EXIT_SOLVED, EXIT_NOT_SOLVED, EXIT_BAD_INPUT, EXIT_NOT_HELD = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


class UsageError(ValueError):
    """Bad input found by a command (exit 2)."""


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the command unwinds like on Ctrl-C."""


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _one_line(err) -> str:
    return one_line(err) or type(err).__name__


OUTPUT_OPTIONS = ("json", "plot", "csv", "animate", "out")  # every option that names a file


def _preflight_outputs(args) -> None:
    for option in OUTPUT_OPTIONS:
        path = getattr(args, option, None)
        if path:
            check_writable(path, f"--{option}")


def _calibrated_area(paths):
    """The piston area [m^2] of each calibration file (a list), or None without one. One file
    stands for every module; several give one module each, base to tip."""
    if not paths:
        return None
    from .actuators import load_calibration

    areas = [float(load_calibration(path).value("area")) for path in paths]
    return areas[0] if len(areas) == 1 else areas


def _module_areas(area, n_modules: int) -> list:
    """One piston area [m^2] per module (UsageError when the files do not match the arm)."""
    areas = area if isinstance(area, list) else [area]
    if len(areas) not in (1, n_modules):
        raise UsageError(
            f"--calibration: {len(areas)} files for {n_modules} modules; give one file for all "
            "modules or one per module, base to tip"
        )
    return areas * n_modules if len(areas) == 1 else areas


def _pressures(forces, area, units: str, n_modules: int):
    """Lines and JSON of each module's pressures P1, P2 in ``units`` from its forces [N]."""
    import numpy as np

    from .io.config import pressure_to_pa

    areas = _module_areas(area, n_modules)
    rows = np.asarray(forces, dtype=float).reshape(n_modules, 2)
    unit = pressure_to_pa(1.0, units)
    lines, table = [], []
    for j, (a, (f1, f2)) in enumerate(zip(areas, rows, strict=True)):
        p1, p2 = f1 / a / unit, f2 / a / unit
        name = f"module {j + 1} " if n_modules > 1 else ""
        lines.append(
            f"{name}pressures: P1 = {p1:.4f} {units}, P2 = {p2:.4f} {units} "
            f"(piston area {a:.4g} m^2)"
        )
        table.append({"P1": p1, "P2": p2, "units": units})
    data = table[0] if n_modules == 1 else {"modules": table, "units": units}
    return lines, data


def _figure(draw, path, size=(5, 5)) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = draw(plt, size)
    _checkpoint()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    _progress(f"wrote {path}")


def _write_json(path, data) -> None:
    _checkpoint()
    write_text(path, json.dumps(data, indent=2))
    _progress(f"wrote {path}")


def _cmd_plan(args) -> int:
    from .io.files import example_path

    if args.example is not None and args.problem is not None:
        raise UsageError("give a PROBLEM.toml or --example NAME, not both")
    if args.example is not None and args.example not in EXAMPLES:
        raise UsageError(f"--example: unknown example {args.example!r} (choose from {EXAMPLES})")
    path = example_path(args.example) if args.example else args.problem
    if path is None:
        raise UsageError("give a PROBLEM.toml or --example")
    if args.starts is not None and args.starts < 1:  # before JAX is imported
        raise UsageError(f"--starts must be >= 1, got {args.starts}")
    _preflight_outputs(args)
    t0 = time.perf_counter()
    from ._compile import cache as _cache
    from .io.config import load_problem

    cache = _cache.enable_compilation_cache()  # before the problem: its checks use it
    area = _calibrated_area(args.calibration)
    problem, settings = load_problem(path, area=area)
    setup_s = time.perf_counter() - t0
    starts = args.starts if args.starts is not None else settings["starts"]
    seed = args.seed if args.seed is not None else settings["seed"]
    if starts < 1:
        raise UsageError(f"--starts must be >= 1, got {starts}")

    from ._core.jit import prng_key
    from .model.body import n_modules
    from .planning.plan import plan

    contact = not args.no_contact
    _progress(
        f"planning {path}: {starts} starts, seed {seed}, contact "
        f"{'on' if contact else 'off'} (first run compiles; cache in {cache})"
    )
    model = args.model if args.model is not None else settings["model"]
    result = plan(problem, prng_key(seed), starts, contact=contact, model=model)
    _checkpoint()
    _progress(
        f"programs: {_cache.stats['loaded']} loaded from the cache, "
        f"{_cache.stats['traced']} traced and compiled"
    )
    print(result.summary())
    print(
        f"where the time went: JAX import and problem {setup_s:.2f} s; programs (planner, "
        f"starts, statics): trace and lower {_cache.seconds['trace']:.2f} s, XLA "
        f"{_cache.seconds['xla']:.2f} s (within compile and verify, summed over the main and "
        "the background compile threads); solve "
        f"{result.solve_s:.2f} s"
        + (f" (contact-adapted refinement {result.refine_s:.2f} s)" if result.refine_s else "")
        + f"; verify {result.verify_s:.2f} s"
    )
    if area is not None:
        lines, pressures = _pressures(
            result.forces, area, settings["units"], n_modules(problem.segment)
        )
        print("\n".join(lines))
    if args.json:  # the backbone points of to_dict cost a program run: only when asked for
        out = result.to_dict()
        if area is not None:
            out["pressures"] = pressures
        _write_json(args.json, out)
    if args.plot:

        def draw(plt, _):
            from .plotting import plot_plan, plot_starts

            fig, axes = plt.subplots(1, 2, figsize=(10, 5))
            plot_plan(result, axes[0])
            plot_starts(result, axes[1])
            fig.tight_layout()
            return fig

        _figure(draw, args.plot)
    return _plan_exit_code(result.status.name)


def _model_option(parser):
    parser.add_argument(
        "--model",
        choices=MODELS,
        default=None,
        help="curvature model (default: [solver] model of the file, else contact-adapted; "
        "global for a follower-force segment): contact-adapted splits each module at its "
        "contacts, so the plan holds on the exact rod; global is the report's whole-module modes",
    )


def _plan_exit_code(status: str) -> int:
    """0 solved (and verified), 3 solved in the model but not held by the statics, 1 otherwise."""
    return {"SOLVED": EXIT_SOLVED, "VERIFICATION_FAILED": EXIT_NOT_HELD}.get(
        status, EXIT_NOT_SOLVED
    )


def _calibrated_tau(paths):
    """The actuator time constant tau [s] of the calibration files (the slowest), or None."""
    if not paths:
        return None
    from .actuators import load_calibration

    return max(float(load_calibration(path).value("tau")) for path in paths)


def trajectory_csv(result, dwell_s: float, area=None, units: str = "psi") -> str:
    """The schedule for the arm's pressure controller: one row a step; columns ``step``,
    ``time_s``, ``N_a1_j``, ``N_a2_j`` per module j (from 1), ``P1_j``, ``P2_j`` (in
    ``units``) with a piston ``area`` [m^2], then ``tip_x_m``, ``tip_y_m``,
    ``tip_heading_rad``."""
    import numpy as np

    from .io.config import pressure_to_pa
    from .model.body import n_modules

    M = n_modules(result.problem.segment)
    F = np.asarray(result.forces, dtype=float).reshape(-1, M, 2)
    cols = ["step", "time_s"]
    cols += [f"N_a{i}_{j + 1}" for j in range(M) for i in (1, 2)]
    if area is not None:
        cols += [f"P{i}_{j + 1}" for j in range(M) for i in (1, 2)]
        areas = np.repeat(_module_areas(area, M), 2)
        P = F.reshape(F.shape[0], -1) / areas / pressure_to_pa(1.0, units)
    cols += ["tip_x_m", "tip_y_m", "tip_heading_rad"]
    lines = [",".join(cols)]
    for k, t in enumerate(result.times(dwell_s)):
        row = [str(k), f"{t:.9g}"] + [f"{v:.9g}" for v in F[k].ravel()]
        if area is not None:
            row += [f"{v:.9g}" for v in P[k]]
        row += [f"{v:.9g}" for v in result.tip_pose[k]]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def _cmd_trajectory(args) -> int:
    for option in ("steps", "starts"):  # before JAX is imported
        value = getattr(args, option)
        if value is not None and value < 1:
            raise UsageError(f"--{option} must be >= 1, got {value}")
    _preflight_outputs(args)
    t0 = time.perf_counter()
    from ._compile import cache as _cache
    from .io.config import load_problem, trajectory_settings

    cache = _cache.enable_compilation_cache()  # before the problem: its checks use it

    area = _calibrated_area(args.calibration)
    tau = _calibrated_tau(args.calibration)
    problem, settings = load_problem(args.problem, area=area)
    traj = settings.get("trajectory") or trajectory_settings()
    setup_s = time.perf_counter() - t0
    steps = args.steps if args.steps is not None else traj["steps"]
    starts = args.starts if args.starts is not None else settings["starts"]
    seed = args.seed if args.seed is not None else settings["seed"]
    dwell_s = traj["dwell"] * tau if tau is not None else 1.0

    from ._core.jit import prng_key
    from .model.body import n_modules
    from .trajectory.schedule import plan_trajectory

    rate = traj["max_force_step"]
    _progress(
        f"trajectory {args.problem}: {steps} steps, {starts} starts, seed {seed}, rate "
        + ("unlimited" if rate is None else f"{rate:g} N per actuator a step")
        + f", {dwell_s:g} s a step"
        + (
            ", Coulomb friction: the frictional plan's schedule, followed step by step"
            if problem.obstacles.frictional
            else ""
        )
        + f" (first run compiles; cache in {cache})"
    )
    model = args.model if args.model is not None else settings["model"]
    result = plan_trajectory(
        problem, prng_key(seed), starts, steps, max_force_step=rate, model=model
    )
    _checkpoint()
    print(result.summary())
    print(
        f"where the time went: JAX import and problem {setup_s:.2f} s; compile "
        f"{result.compile_s:.2f} s; solve {result.solve_s:.2f} s; verify {result.verify_s:.2f} s"
    )
    out = result.to_dict(dwell_s)
    out["dwell_s"] = dwell_s
    if area is not None:
        out["pressures"] = [
            _pressures(f, area, settings["units"], n_modules(problem.segment))[1]
            for f in result.forces
        ]
    if args.json:
        _write_json(args.json, out)
    if args.csv:
        _checkpoint()
        write_text(args.csv, trajectory_csv(result, dwell_s, area, settings["units"]))
        _progress(f"wrote {args.csv}")
    if args.plot:

        def draw(plt, _):
            from .plotting import plot_schedule, plot_trajectory

            fig, axes = plt.subplots(1, 2, figsize=(11, 5))
            plot_trajectory(result, axes[0])
            plot_schedule(result, axes[1], area=area, units=settings["units"])
            fig.tight_layout()
            return fig

        _figure(draw, args.plot)
    if args.animate:
        from .plotting import animate_trajectory

        _checkpoint()
        animate_trajectory(result, args.animate)
        _progress(f"wrote {args.animate}")
    return EXIT_SOLVED if result.status.name == "SOLVED" else EXIT_NOT_SOLVED


def _cmd_statics(args) -> int:
    import numpy as np

    from .io.config import load_problem, pressure_to_pa
    from .model.body import force_shape, n_modules

    if (args.forces is None) == (args.pressures is None):
        raise UsageError("give exactly one of --forces N_A1 N_A2 ... and --pressures P1 P2 ...")
    _preflight_outputs(args)
    area = _calibrated_area(args.calibration)
    if args.pressures is not None and area is None:
        raise UsageError("--pressures needs --calibration FILE (smoothcurve calibrate)")
    problem, settings = load_problem(args.problem, require_target=False, area=area)
    seg = problem.segment
    M = n_modules(seg)
    given = args.forces if args.forces is not None else args.pressures
    option = "--forces" if args.forces is not None else "--pressures"
    if len(given) != 2 * M:
        raise UsageError(
            f"{option} takes 2 numbers per module (N_a1 N_a2 of module 1, then module 2, ...): "
            f"{2 * M} for this arm of {M}, got {len(given)}"
        )
    if args.pressures is not None:
        areas = np.repeat(_module_areas(area, M), 2)
        args.forces = [a * pressure_to_pa(p, args.units) for a, p in zip(areas, given, strict=True)]
        _progress(f"pressures {args.pressures} {args.units} -> forces {args.forces} N")

    from ._compile.cache import enable_compilation_cache
    from .model.shape import shape_of
    from .statics.describe import shape_json, shape_lines
    from .statics.solve import solve_statics
    from .statics.status import StaticsStatus

    enable_compilation_cache()
    f = np.asarray(args.forces, dtype=float).reshape(force_shape(seg))
    n_check = max(problem.n_check, 40)
    model = model_for(args.model or settings["model"], seg.follower_force)
    if args.from_state or problem.obstacles.frictional:
        return _frictional_statics(args, problem, f, model, area)
    if model is Model.GLOBAL:
        sol, ref = solve_statics(seg, f, problem.obstacles, n_check=n_check), None
    else:
        from .statics.adapted import solve_statics_adapted

        sol, ref = solve_statics_adapted(seg, f, problem.obstacles, n_check=n_check)
    _checkpoint()
    q, tip, contacts = (sol.q, sol.tip_pose, sol.contacts) if ref is None else (
        ref.global_q(seg), ref.tip_pose, ref.contacts
    )  # fmt: skip
    lines = [
        f"status: {sol.status.name.lower()} ({sol.message})",
        *shape_lines(shape_of(seg, q, None if ref is None else ref.pieces), f),
    ]
    lines += [
        f"tip pose: [{tip[0]:.6f} m, {tip[1]:.6f} m, {tip[2]:.6f} rad]",
        f"stable: {'yes' if sol.stable else 'no'}" + (f" ({sol.reason})" if sol.reason else ""),
        f"equilibrium residual: {sol.residuals['equilibrium']:.3e} N m",
    ]
    if ref is not None:
        lines.append(
            f"model: contact-adapted ({len(ref.pieces.module)} pieces; the global model's tip "
            f"was {np.linalg.norm(np.asarray(sol.tip_pose[:2]) - tip[:2]):.3g} m away; "
            f"adapted residual {ref.residual:.1e})"
        )
    for s, fk, k in contacts:
        where = "s" if M > 1 else "sigma"
        lines.append(f"contact: {where} = {s:.4f}, force = {fk:.4f} N, obstacle {k}")
    out = sol.to_dict(seg, f)
    if ref is not None:  # the adapted shape replaces the global one
        out.pop("q", None)
        out.update(shape_json(shape_of(seg, pieces=ref.pieces), f, contacts))
        out["tip_pose"] = [float(v) for v in tip]
        out["residuals"]["adapted"] = ref.residual
    out["obstacles"] = problem.obstacles.to_json()
    if area is not None:
        more, out["pressures"] = _pressures(f, area, args.units, M)
        lines += more
    print("\n".join(lines))
    if args.json:
        _write_json(args.json, out)
    if args.plot:

        def draw(plt, size):
            from .plotting import plot_statics

            fig, ax = plt.subplots(figsize=size)
            plot_statics(seg, sol, problem.obstacles, ax, adapted=ref)
            return fig

        _figure(draw, args.plot)
    return EXIT_SOLVED if sol.status == StaticsStatus.SOLVED else EXIT_NOT_SOLVED


def _frictional_statics(args, problem, f, model: Model, area) -> int:
    """``smoothcurve statics`` with friction: the load path from rest, or from ``--from``."""
    from .io.files import read_text
    from .model.body import n_modules
    from .model.shape import shape_of
    from .statics.describe import frictional_json, shape_lines
    from .statics.friction import FrictionalEquilibrium
    from .statics.solve import solve_statics

    seg = problem.segment
    if model is Model.GLOBAL or seg.follower_force:
        raise UsageError(
            "friction is modelled in the contact-adapted model without the follower force; "
            "drop --model global (or [solver] model) and follower_force"
        )
    previous = None
    if args.from_state:
        try:
            data = json.loads(read_text(args.from_state))
            previous = FrictionalEquilibrium.from_json(data, seg, problem.obstacles)
        except (OSError, ValueError) as err:
            raise UsageError(f"--from {args.from_state}: {one_line(err)}") from None
    eq = solve_statics(seg, f, problem.obstacles, previous=previous)
    _checkpoint()
    M, tip = n_modules(seg), eq.tip_pose
    start = f"from {args.from_state}" if previous is not None else "from rest"
    lines = [
        f"status: {eq.status.name.lower()} ({eq.message})" + (f": {eq.reason}" * bool(eq.reason)),
        *shape_lines(shape_of(seg, pieces=eq.pieces), f),
        f"tip pose: [{tip[0]:.6f} m, {tip[1]:.6f} m, {tip[2]:.6f} rad]",
        f"load path: {start}, {eq.steps} steps; model: contact-adapted with friction",
    ]
    for c in eq.contacts:
        where = f"s = {c.module + c.sigma:.4f}" if M > 1 else f"sigma = {c.sigma:.4f}"
        lines.append(
            f"contact: {where}, force = {c.force:.4f} N, friction force = {c.friction_force:.4f}"
            f" N ({c.state}, {100 * c.friction_used:.0f}% of the cone), obstacle {c.obstacle}"
        )
    out = frictional_json(seg, eq)
    out["obstacles"] = problem.obstacles.to_json()
    if area is not None:
        more, out["pressures"] = _pressures(f, area, args.units, M)
        lines += more
    print("\n".join(lines))
    if args.json:
        _write_json(args.json, out)
    if args.plot:

        def draw(plt, size):
            from .plotting import plot_frictional

            fig, ax = plt.subplots(figsize=size)
            plot_frictional(seg, eq, problem.obstacles, ax)
            return fig

        _figure(draw, args.plot)
    return EXIT_SOLVED if eq.status.successful else EXIT_NOT_SOLVED


def _cmd_batch(args) -> int:
    from .io.files import read_text
    from .jobs.distributed import part_path

    for option in ("starts", "chunk"):
        if getattr(args, option) < 1:
            raise UsageError(f"--{option} must be >= 1, got {getattr(args, option)}")
    if args.distributed and args.hosts is not None:
        raise UsageError("give --distributed or --hosts N --host I, not both")
    if (args.hosts is None) != (args.host is None):
        raise UsageError("give --hosts N and --host I together")
    if args.hosts is not None and not 0 <= args.host < args.hosts:
        raise UsageError(f"--host must be in 0 .. {args.hosts - 1}, got {args.host}")
    read_text(args.problems, "problems file (JSON lines)")  # readable, before JAX loads
    share = (args.host, args.hosts) if args.hosts is not None else (0, 1)
    if args.distributed:
        from .jobs.distributed import initialize

        share = initialize()
    out = part_path(args.out, *share)
    check_writable(out, "--out")
    if args.devices is not None and args.devices < 1:
        raise UsageError(f"--devices must be >= 1, got {args.devices}")

    from ._compile import cache as _cache
    from .jobs.batch import run_batch

    cache = _cache.enable_compilation_cache()
    _progress(
        f"batch {args.problems} -> {out}: {args.starts} starts a problem, {args.chunk} problems "
        f"a call, seed {args.seed}, share {share[0]} of {share[1]} (cache in {cache})"
    )
    summary = run_batch(
        args.problems,
        out,
        n_starts=args.starts,
        chunk=args.chunk,
        seed=args.seed,
        share=share,
        devices=args.devices,
    )
    _checkpoint()
    print(summary.line())
    return EXIT_SOLVED


def _cmd_warmup(args) -> int:
    from .io.files import example_path, read_text

    for name in args.example or ():
        if name not in EXAMPLES:
            raise UsageError(f"--example: unknown example {name!r} (choose from {EXAMPLES})")
    if args.starts is not None and args.starts < 1:
        raise UsageError(f"--starts must be >= 1, got {args.starts}")
    paths = [example_path(name) for name in args.example or ()] + list(args.problems)
    if not paths:
        paths = [example_path()]
    for path in paths:
        read_text(path, "problem file (TOML)")  # readable, before JAX loads
    from ._compile import cache as _cache
    from ._core.jit import prng_key
    from .io.config import load_problem
    from .planning.plan import plan

    cache = _cache.enable_compilation_cache()
    _progress(f"warming up {len(paths)} problem(s) into {cache}")

    def report(name: str, seconds: float, how: str) -> None:
        _progress(f"  {name}: {how} and compiled in {seconds:.1f} s")

    _cache.reporters.append(report)
    try:
        for path in paths:
            t0 = time.perf_counter()
            problem, settings = load_problem(path)
            starts = args.starts if args.starts is not None else settings["starts"]
            _progress(f"{path}: {starts} starts, model {settings['model'] or 'default'}")
            result = plan(problem, prng_key(settings["seed"]), starts, model=settings["model"])
            _checkpoint()
            _progress(
                f"{path}: ready in {time.perf_counter() - t0:.1f} s "
                f"(the plan itself: {result.status.name.lower()})"
            )
    finally:
        _cache.reporters.remove(report)
    return EXIT_SOLVED


def _cmd_replan(args) -> int:
    from .io.files import read_text
    from .io.poses import read_targets, with_obstacles

    if args.starts is not None and args.starts < 1:  # before JAX is imported
        raise UsageError(f"--starts must be >= 1, got {args.starts}")
    rows = read_targets(read_text(args.targets, "targets file (CSV)"), args.targets)
    obstacles_text = read_text(args.obstacles, "obstacles file (CSV)") if args.obstacles else None
    read_text(args.problem, "problem file (TOML)")
    check_writable(args.out, "--out")
    from ._compile import cache as _cache
    from .io.config import load_problem

    cache = _cache.enable_compilation_cache()
    problem, settings = load_problem(args.problem)
    if obstacles_text is not None:
        rows, notes = with_obstacles(rows, obstacles_text, args.obstacles, problem.obstacles.count)
        for note in notes:
            _progress(f"note: {note}")
    starts = args.starts if args.starts is not None else settings["starts"]
    seed = args.seed if args.seed is not None else settings["seed"]
    model = args.model if args.model is not None else settings["model"]
    from .planning.replan import Replanner

    replanner = Replanner(problem, model=model, n_starts=starts, key=seed, exact=args.exact)
    _progress(
        f"replanning {args.problem}: {len(rows)} target rows from {args.targets}, cold plans "
        f"with {starts} starts, seed {seed} (the first plan compiles; cache in {cache})"
    )
    seconds, solved, warm, invalid = [], 0, 0, 0
    with open(args.out, "w", encoding="utf-8") as out:  # a line a row, written as it goes

        def emit(line: dict) -> None:
            out.write(json.dumps(line) + "\n")
            out.flush()

        for row in rows:
            _checkpoint()
            where, error = {"row": row.number, "line": row.line}, row.error
            if not error:
                t0 = time.perf_counter()
                try:
                    result = replanner.plan(target=row.target, obstacles=row.centers)
                except ValueError as err:  # the problem refuses the row (PlanningProblem)
                    error = f"{args.targets} line {row.line}: {_one_line(err)}"
                else:
                    seconds.append(time.perf_counter() - t0)
            if error:
                invalid += 1
                _progress(f"skipped: {error}")
                emit({**where, "status": "invalid", "message": error})
                continue
            solved += result.status.name == "SOLVED"
            warm += bool(result.warm)
            line = {**where, **result.to_dict()}
            if not result.warm:
                line["cold_reason"] = replanner.reason
            emit(line)
        planned = len(seconds)
        total = sum(seconds)
        summary = {
            "rows": len(rows),
            "planned": planned,
            "invalid": invalid,
            "solved_fraction": solved / planned if planned else 0.0,
            "warm_fraction": warm / planned if planned else 0.0,
            "rate_hz": planned / total if total else 0.0,
            "median_ms": 1e3 * sorted(seconds)[planned // 2] if planned else None,
        }
        emit({"summary": summary})
    print(
        f"replanned {planned} of {len(rows)} rows ({invalid} invalid): "
        f"{100 * summary['solved_fraction']:.1f}% solved, "
        f"{100 * summary['warm_fraction']:.1f}% warm, {summary['rate_hz']:.1f} plans/s "
        "(the first, cold plan's compile included)"
    )
    _progress(f"wrote {args.out}")
    return EXIT_SOLVED if planned == len(rows) and solved == planned else EXIT_NOT_SOLVED


def _cmd_merge(args) -> int:
    from .jobs.distributed import merge

    check_writable(args.out, "--out")
    n = merge(args.parts, args.out)
    _progress(f"wrote {args.out}: {n} lines from {len(args.parts)} parts")
    return EXIT_SOLVED


def _cmd_calibrate(args) -> int:
    from .actuators import calibrate, plot_calibration, save_calibration

    _preflight_outputs(args)
    result = calibrate(args.data_dir)
    print(result.summary())
    if args.json:
        save_calibration(result, args.json)
        _progress(f"wrote {args.json}")
    if args.plot:
        plot_calibration(result, args.plot)
        _progress(f"wrote {args.plot}")
    return EXIT_SOLVED


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints its usage too)
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="smoothcurve", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser(
        "plan",
        help="plan forces, contacts and shape for a target pose",
        epilog="exit codes: 0 solved (and held by the forward statics), 1 not reached, 2 bad "
        "input, 3 solved in the model but not held by the forward statics (verification_failed), "
        "130/143 interrupted",
    )
    p.add_argument("problem", nargs="?", help="problem file (TOML)")
    p.add_argument(
        "--example",
        nargs="?",
        const=EXAMPLES[0],
        metavar="NAME",
        help="use a built-in example: on_the_rod (the default: one module leaning on an "
        "obstacle, a target the exact rod reaches), behind_obstacle (the report's target, "
        "planted in the global model), three_modules (a three-module arm leaning on an "
        "obstacle) or wall_and_post",
    )
    p.add_argument("--starts", type=int, help="number of random starts (default 64)")
    p.add_argument("--seed", type=int, help="PRNG seed of the starts (default 0)")
    p.add_argument("--no-contact", action="store_true", help="fix all contact forces at zero")
    _model_option(p)
    p.add_argument("--json", metavar="OUT.json", help="write the result as JSON")
    p.add_argument("--plot", metavar="OUT.png", help="draw the plan and the spread of starts")
    p.add_argument(
        "--calibration",
        nargs="+",
        metavar="FILE",
        help="module calibration (JSON) for pressures: one file for all modules or one per module",
    )
    p.set_defaults(func=_cmd_plan)
    t = sub.add_parser(
        "trajectory",
        help="plan a quasi-static schedule of forces from rest to the target, proved executable",
        epilog="exit codes: 0 solved (an executable schedule), 1 not solved, 2 bad input, "
        "130/143 interrupted",
    )
    t.add_argument("problem", help="problem file (TOML), with an optional [trajectory] section")
    t.add_argument("--steps", type=int, help="steps after the start (default 20)")
    t.add_argument("--starts", type=int, help="number of starts (default 64)")
    t.add_argument("--seed", type=int, help="PRNG seed of the starts (default 0)")
    t.add_argument("--json", metavar="T.json", help="write the schedule as JSON")
    t.add_argument("--csv", metavar="SCHEDULE.csv", help="write the schedule as CSV (a row a step)")
    t.add_argument("--plot", metavar="T.png", help="draw the shapes and the force schedule")
    t.add_argument("--animate", metavar="T.gif", help="write an animation of the steps (GIF)")
    _model_option(t)
    t.add_argument(
        "--calibration",
        nargs="+",
        metavar="FILE",
        help="module calibration (JSON): pressures and the time constant of the dwell",
    )
    t.set_defaults(func=_cmd_trajectory)
    s = sub.add_parser("statics", help="equilibrium of given actuator forces among the obstacles")
    s.add_argument("problem", help="problem file (TOML); [target] is optional")
    s.add_argument(
        "--forces",
        type=float,
        nargs="+",
        metavar="N",
        help="actuator forces in N: N_a1 N_a2 of each module, base to tip (2 per module)",
    )
    s.add_argument(
        "--pressures",
        type=float,
        nargs="+",
        metavar="P",
        help="actuator pressures P1 P2 of each module (2 per module), with --calibration",
    )
    s.add_argument(
        "--units",
        default="psi",
        choices=["psi", "kPa", "Pa"],
        help="units of --pressures (default psi)",
    )
    s.add_argument(
        "--calibration",
        nargs="+",
        metavar="FILE",
        help="module calibration (JSON): one file for all modules or one per module",
    )
    _model_option(s)
    s.add_argument(
        "--from",
        dest="from_state",
        metavar="STATE.json",
        help="load on from this earlier equilibrium (a --json of statics with friction): its "
        "contacts' stick states and material points; default: from rest",
    )
    s.add_argument("--json", metavar="OUT.json", help="write the result as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="draw the equilibrium")
    s.set_defaults(func=_cmd_statics)
    c = sub.add_parser("calibrate", help="fit actuator and module parameters from bench CSVs")
    c.add_argument("data_dir", metavar="DATA_DIR", help="folder with the calibration CSV files")
    c.add_argument("--json", metavar="OUT.json", help="write the calibration as JSON")
    c.add_argument("--plot", metavar="OUT.png", help="draw data against the fits")
    c.set_defaults(func=_cmd_calibrate)
    b = sub.add_parser(
        "batch",
        help="plan every problem of a JSON-lines file into a JSON-lines file (resumable)",
        description="Plan one problem a line: a JSON object with an 'id' and the sections of a "
        "problem file. Writes one line a problem to --out ({'id': ..., 'line': ...} and the "
        "plan's JSON; 'status': 'invalid' and a message for a bad line). A rerun skips what "
        "--out already holds; a stop loses at most the call in flight.",
        epilog="exit codes: 0 the batch ran (each line has its own status), 2 bad input, "
        "130/143 interrupted (rerun to resume)",
    )
    b.add_argument("problems", metavar="PROBLEMS.jsonl", help="problems, one JSON object a line")
    b.add_argument("--out", required=True, metavar="RESULTS.jsonl", help="results (appended)")
    b.add_argument("--starts", type=int, default=64, help="random starts a problem (default 64)")
    b.add_argument("--chunk", type=int, default=256, help="problems a compiled call (default 256)")
    b.add_argument("--seed", type=int, default=0, help="PRNG seed, with each id (default 0)")
    b.add_argument(
        "--devices", type=int, help="local devices to spread each call over (default all)"
    )
    b.add_argument("--hosts", type=int, help="number of shares (hosts) of the file")
    b.add_argument("--host", type=int, help="this host's share, 0 .. hosts-1")
    b.add_argument(
        "--distributed",
        action="store_true",
        help="join the cluster (jax.distributed) and take the share from it; see "
        "smoothcurve.jobs.distributed",
    )
    b.set_defaults(func=_cmd_batch)
    r = sub.add_parser(
        "replan",
        help="plan a sequence of targets (and obstacle positions), each warm from the last",
        description="Plan one target pose a row of --targets (CSV, header x_m,y_m,heading_rad), "
        "each from the last answer (sc.Replanner): a cold multi-start only for the first row "
        "and where the warm solve fails. --obstacles (CSV, header obstacle,x_m,y_m) moves the "
        "problem's obstacles: one line per obstacle per target row, in order (rows past its "
        "end keep the last centres). Writes one line a row to --out as it goes: the plan's JSON "
        "with 'row', 'line', 'warm' and its 'timing' ('cold_reason' for a cold plan); a bad row "
        "is reported with its line number, written as 'status': 'invalid' and skipped. The "
        "last line is a summary: the rate and the fractions solved and warm.",
        epilog="exit codes: 0 every row planned and solved, 1 a row not solved or invalid, 2 bad "
        "input (a file, a header, the problem), 130/143 interrupted (the lines written so far "
        "stay, each complete)",
    )
    r.add_argument("problem", metavar="PROBLEM.toml", help="problem file (TOML)")
    r.add_argument("--targets", required=True, metavar="PATH.csv", help="target poses, one a row")
    r.add_argument("--obstacles", metavar="OBST.csv", help="obstacle centres for each row")
    r.add_argument("--out", required=True, metavar="PLANS.jsonl", help="one plan a row")
    r.add_argument("--starts", type=int, help="starts of a cold plan (default: the file's)")
    r.add_argument("--seed", type=int, help="PRNG seed of the cold plans (default: the file's)")
    _model_option(r)
    r.add_argument(
        "--exact",
        action="store_true",
        help="also apply each plan's forces to the exact elastic rod (SciPy; slower)",
    )
    r.set_defaults(func=_cmd_replan)
    m = sub.add_parser("merge", help="join the part files of a distributed batch")
    m.add_argument("parts", nargs="+", metavar="PART.jsonl", help="the hosts' results files")
    m.add_argument("--out", required=True, metavar="RESULTS.jsonl", help="merged results")
    m.set_defaults(func=_cmd_merge)
    w = sub.add_parser(
        "warmup",
        help="compile and store the programs that plans of these problems need",
        description="Plan each problem once with its file's settings, so that the compilation "
        "cache (~/.cache/smoothcurve/jax, or $SMOOTHCURVE_CACHE_DIR) holds every program its "
        "`smoothcurve plan` needs; a later first run then compiles nothing. Without arguments: "
        "the default example.",
        epilog="exit codes: 0 warmed up, 2 bad input, 130/143 interrupted",
    )
    w.add_argument("problems", nargs="*", metavar="PROBLEM.toml", help="problem files (TOML)")
    w.add_argument(
        "--example",
        action="append",
        nargs="?",
        const=EXAMPLES[0],
        metavar="NAME",
        help=f"a built-in example (repeatable): {', '.join(EXAMPLES)}",
    )
    w.add_argument("--starts", type=int, help="starts, if not the file's (default: the file's)")
    w.set_defaults(func=_cmd_warmup)
    return parser


# The signal that interrupted the run, kept as well as raised: JAX's tracing has bare
# ``except:`` clauses (e.g. its cached broadcast-shape helper), and an interrupt that lands in
# one is swallowed there. _checkpoint() raises it again before any output is written.
_pending: list = []


def _on_sigterm(signum, frame):
    _pending.append(_Terminated)
    raise _Terminated


def _on_sigint(signum, frame):
    _pending.append(KeyboardInterrupt)
    raise KeyboardInterrupt


def _unraisable(hook_args) -> None:
    """An interrupt raised where Python cannot propagate it (a garbage-collection callback, such
    as JAX's ``_xla_gc_callback``, or a finalizer) is kept in ``_pending`` and raised again by
    _checkpoint(): it is not printed as an "Exception ignored" traceback."""
    if isinstance(hook_args.exc_value, (KeyboardInterrupt, _Terminated)):
        return
    sys.__unraisablehook__(hook_args)


def _checkpoint() -> None:
    """Raise an interrupt that arrived and was swallowed on the way (see ``_pending``)."""
    if _pending:
        raise _pending[0]


def main(argv=None) -> int:
    """Run one command; returns its exit code (see the module docstring and ``--help``)."""
    args = build_parser().parse_args(argv)
    in_main = threading.current_thread() is threading.main_thread()  # signals: main only
    previous = (
        (signal.signal(signal.SIGTERM, _on_sigterm), signal.signal(signal.SIGINT, _on_sigint))
        if in_main
        else None
    )
    previous_hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    _pending.clear()
    try:
        code = args.func(args)
        _checkpoint()
        return code
    except (UsageError, FileError, ValueError, NotImplementedError) as err:
        # ConfigError is a ValueError: every validation in the package raises one
        _progress(f"error: {_one_line(err)}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _progress("interrupted (Ctrl-C): stopped, no partial output left")
        return EXIT_INTERRUPTED
    except _Terminated:
        _progress("terminated (SIGTERM): stopped, no partial output left")
        return EXIT_TERMINATED
    except Exception as err:
        if os.environ.get("SMOOTHCURVE_DEBUG"):
            raise
        _progress(
            f"error: unexpected {type(err).__name__}: {_one_line(err)} (a bug: please report it; "
            "SMOOTHCURVE_DEBUG=1 shows the traceback)"
        )
        return EXIT_NOT_SOLVED
    finally:
        sys.unraisablehook = previous_hook
        if in_main:
            signal.signal(signal.SIGTERM, previous[0])
            signal.signal(signal.SIGINT, previous[1])


def entry() -> None:
    """The ``smoothcurve`` console script: :func:`main`, then exit with its code.

    The process leaves without the interpreter's shutdown (``os._exit``), once its output is
    flushed. After an interrupt it leaves at once: JAX may still hold compiler threads, and a
    normal interpreter shutdown beside them can crash. After a finished command the exit
    handlers run first, as at a normal exit (``atexit``: the settling of the programs that
    background threads are still building, :func:`smoothcurve._compile.cache._settle_at_exit`, and
    JAX's shutdown of ``jax.distributed``, which the other processes of a batch wait for); only
    the teardown of the interpreter's objects (JAX's and XLA's) is skipped, a sizeable share of
    a short repeat ``plan --example``. Outputs are atomic and their
    temporary files are already removed, so nothing is lost by skipping it.
    """
    code = main()
    if code not in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        atexit._run_exitfuncs()  # what sys.exit would run first (logging's flush among them)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
