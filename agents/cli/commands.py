"""The ``maglev`` commands: each validates its arguments, then runs, and returns the exit status.

Physics commands (modes, simulate, tune, reproduce) are written on ``maglev_env``; evaluate, train, benchmark and
sweep call the rooms of ``agents``, each imported only when its command runs (``maglev modes`` does not pay for
torch).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from maglev_env.params import CONFIG_DIR, ParameterError, check_range, load_guideway, load_solver

from ..common.defaults import G_M_S2, SPEED_GRID_KMH
from ..common.files import atomic_path, check_output_path, refuse_output_is_input
from ..common.parsing import parse_speeds, parse_vehicles


def _package_configs() -> list[tuple[str, Path]]:
    """The package's own YAML files (guideway, solver, vehicles, ...), inputs of every physics command."""
    return [("the package configuration", p) for p in sorted(CONFIG_DIR.glob("*.yaml"))]


def _solver_from(args):
    """SolverParams of the YAML with the command's --dt / --modes, where given."""
    return load_solver(time_step_s=getattr(args, "dt", None), n_modes=getattr(args, "modes", None))


def cmd_modes(args) -> int:
    from maglev_env.modes import guideway_modes

    n = check_range("n", args.n, 0, 500, integer=True)
    guideway = load_guideway(args.guideway)
    md = guideway_modes(guideway, n)
    if args.json:
        print(json.dumps({"omega": md.omega_rad_s.tolist(), "period": md.period_s.tolist()}))
    else:
        print(f"{'mode':>4} {'family':>13} {'lambda':>10} {'omega (rad/s)':>14} {'f (Hz)':>9} {'T (s)':>8}")
        for j in range(md.n):
            family = "antisymmetric" if md.kind[j] == 0 else "symmetric"
            if guideway.n_spans == 1:
                family = "sine"
            print(f"{j + 1:>4} {family:>13} {md.lam[j]:>10.6f} {md.omega_rad_s[j]:>14.4f} "
                  f"{md.omega_rad_s[j] / 6.283185307179586:>9.4f} {md.period_s[j]:>8.4f}")
    return 0


def cmd_simulate(args) -> int:
    from maglev_env.solver import check_gains, simulate

    check_output_path(args.out, "--out", "file")  # before the run, not after it
    refuse_output_is_input([("--out", args.out)], [("--guideway", args.guideway), *_package_configs()])
    vehicles = parse_vehicles(args.vehicle, args.h0)
    if len(vehicles) != 1:
        raise ParameterError("vehicle: simulate takes one vehicle")
    vehicle = vehicles[0]
    speed = parse_speeds(args.speed_kmh)
    if len(speed) != 1:
        raise ParameterError("speed_kmh: simulate takes one speed")
    gains = check_gains(args.kp, args.ki, args.kd)
    solver = _solver_from(args)
    result = simulate(vehicle, speed[0], gains, load_guideway(args.guideway), solver)
    result.write_csv(args.out)
    s = result.summary
    print(f"{vehicle.name} at {speed[0]:g} km/h, Kp={gains[0]:g} Ki={gains[1]:g} Kd={gains[2]:g}: {result.status}; "
          f"min gap {s['min_gap'] * 1e3:.3f} mm, max |h-h0|/h0 {s['max_gap_dev']:.3f}, "
          f"max carriage acc {s['max_acc_carriage'] / G_M_S2:.4f} g, max wheel-set acc "
          f"{s['max_acc_wheel'] / G_M_S2:.4f} g; {s['n_steps']} steps, <= {s['max_iterations_used']} iterations; "
          f"wrote {args.out}")
    if s["n_unconverged"]:
        print(f"maglev: error: {s['n_unconverged']} solver steps did not converge within "
              f"{solver.max_iterations} iterations (tolerance {solver.tolerance:g})", file=sys.stderr)
        return 3
    return 0


def cmd_tune(args) -> int:
    from maglev_env.tuning import tune_many

    vehicles = parse_vehicles(args.vehicle, args.h0)
    speeds = list(SPEED_GRID_KMH) if args.sweep else parse_speeds(args.speed_kmh)
    pairs = [(v, s) for v in vehicles for s in speeds]
    guideway, solver = load_guideway(args.guideway), _solver_from(args)
    # a speed at which the vehicle crosses with Kp = 0 has no critical gain: refused (exit 2) before the search
    results = tune_many([p[0] for p in pairs], [p[1] for p in pairs], guideway, solver, refuse_untunable=True)
    keys = ["K_cr", "T_cr", "Kp", "Ki", "Kd", "T_cr_source"]
    if args.json:
        def value(r, k):
            v = getattr(r, k)
            return None if isinstance(v, float) and v != v else v  # NaN -> null for infeasible cases

        rows = [{"vehicle": r.vehicle, "speed_kmh": r.speed_kmh, **{k: value(r, k) for k in keys},
                 **({"reason": r.reason} if not r.feasible else {})} for r in results]
        print(json.dumps(rows[0] if len(rows) == 1 else rows))
    else:
        print(f"{'vehicle':>7} {'km/h':>6} {'K_cr':>10} {'T_cr (s)':>9} {'L/v (s)':>8} {'Kp':>10} {'Ki':>10} "
              f"{'Kd':>10}  T_cr from")
        for r in results:
            lv = load_guideway(args.guideway).span_length_m / (r.speed_kmh / 3.6)
            print(f"{r.vehicle:>7} {r.speed_kmh:>6g} {r.K_cr:>10.4f} {r.T_cr:>9.4f} {lv:>8.4f} {r.Kp:>10.4f} "
                  f"{r.Ki:>10.4f} {r.Kd:>10.4f}  {r.T_cr_source}")
    infeasible = [r for r in results if not r.feasible]
    for r in infeasible:
        print(f"maglev: note: {r.vehicle} at {r.speed_kmh:g} km/h has no Z-N gains with flux-only feedback: "
              f"{r.reason}", file=sys.stderr)
    return 1 if len(infeasible) == len(results) else 0


def cmd_reproduce(args) -> int:
    from ..evaluation.paper_figures import reproduce

    check_output_path(args.out, "--out", "dir")
    out = reproduce(args.out)
    print((out / "report.md").read_text().split("## Figures")[0])
    print(f"wrote figures, CSV and report.md to {out}")
    return 0


def cmd_evaluate(args) -> int:
    """``maglev evaluate``: validate everything first, then run."""
    from maglev_env.core import make_config
    from maglev_env.solver import CSV_COLUMNS, check_gains, check_record_memory, crossing_steps
    from maglev_env.tasks import env_settings

    from ..controllers import CONTROLLERS, GAIN_CONTROLLERS, REGISTRY
    from ..evaluation import MAX_SEED, episodes_to_json, evaluate, format_table, write_trace
    from ..evaluation.report import convergence_note
    from ..policies import policy_env_kwargs

    if args.trace is not None:
        check_output_path(args.trace, "--trace", "file")
    if getattr(args, "video", None) is not None:
        from ..evaluation.video import check_video_options

        check_video_options(args.video, args.video_slowdown)
    inputs = _package_configs()
    if str(args.controller).endswith(".zip"):
        from ..policies.bundle import model_files

        inputs = [("--controller", f) for _, f in model_files(args.controller)] + inputs
    refuse_output_is_input([("--trace", args.trace), ("--video", getattr(args, "video", None))], inputs)
    seed = check_range("seed", args.seed, 0, MAX_SEED, low_open=False, integer=True)
    vehicles = parse_vehicles(args.vehicle)
    speeds = parse_speeds(args.speed_kmh)
    spec = args.controller
    if spec not in CONTROLLERS:
        if not str(spec).endswith(".zip"):
            raise ParameterError(f"controller must be one of {', '.join(CONTROLLERS)} or a model .zip path, got {spec!r}")
        if not Path(spec).is_file():
            raise ParameterError(f"controller: no model file {spec!r}")
    gains = {"kp": args.kp, "ki": args.ki, "kd": args.kd}
    takes_gains = spec in REGISTRY and "gains" in REGISTRY[spec].needs  # the record says (paper-pid)
    if takes_gains:
        if args.kp is None:
            raise ParameterError(f"kp is required for --controller {spec} (ki and kd default to 0)")
        check_gains(args.kp, args.ki or 0.0, args.kd or 0.0)
    elif any(v is not None for v in gains.values()):
        raise ParameterError(f"--kp/--ki/--kd only apply to --controller {', '.join(GAIN_CONTROLLERS)}")
    env_kwargs = {}
    if str(spec).endswith(".zip"):
        env_kwargs = policy_env_kwargs(spec)
    if args.trace:  # the trace keeps every control step of the first episode: refuse one that cannot fit
        config = make_config(dict(env_kwargs))
        period_s = config.dt_s * config.control_substeps
        length_m = (config.guideway or load_guideway()).length_m
        check_record_memory(1, crossing_steps(length_m, speeds[0] / 3.6, period_s), len(CSV_COLUMNS),
                            speeds[0], period_s)
    task = getattr(args, "task", "smooth")
    # the task the command names over the policy's own settings, the benchmark's plant of this seed over both:
    # the same cell, the same J (maglev_env.tasks)
    env_kwargs = env_settings(task, seed, env_kwargs)
    episodes, trace = evaluate(spec, vehicles, speeds, seeds=(seed,), env_kwargs=env_kwargs, task=task,
                               gains=gains if takes_gains else None, trace=bool(args.trace))
    if args.trace:
        with atomic_path(args.trace) as tmp:
            write_trace(tmp, trace)
    if getattr(args, "video", None) is not None:  # the first episode again, drawn (agents.evaluation.video)
        from ..evaluation.video import record_video

        done = record_video(args.video, spec, vehicles[0], speeds[0], seed, env_kwargs,
                            gains if takes_gains else None, slowdown=args.video_slowdown, task=task)
        print(f"wrote {done['path']}: {done['frames']} frames, {done['slowdown']:.3g}x slower than real time, "
              f"{done['end']} ({done['seconds']:.1f} s)", file=sys.stderr)
    if args.json:
        print(episodes_to_json(episodes))
        note = convergence_note(episodes)
        if note:
            print(f"maglev: note: {note}", file=sys.stderr)
    else:
        print(format_table(episodes))
        if args.trace:
            print(f"wrote {args.trace}")
    return 0
def cmd_train(args) -> int:
    """``maglev train``: the final line gives the steps actually trained in this chunk and the model's total.

    A KeyboardInterrupt propagates after the interrupted model is saved: the command line maps it to 130.
    ``args.checkpoint_freq`` (``--checkpoint-freq``, env steps), where the parser has it, sets the checkpoint period.
    """
    from ..training import train

    out = train(args.algo, args.config, args.timesteps, args.seed, args.out, args.resume,
                progress_bar=not args.no_progress,
                checkpoint_freq_steps=getattr(args, "checkpoint_freq", None))
    info = json.loads((out / "training_time.json").read_text())
    chunk = info["chunks"][-1]
    total = "" if len(info["chunks"]) == 1 else f"; {info['timesteps']} steps in all over {len(info['chunks'])} chunks"
    print(f"trained {args.algo} for {chunk['timesteps']} steps in {chunk['wall_s']:.0f} s "
          f"({chunk['timesteps'] / max(chunk['wall_s'], 1e-9):.0f} steps/s){total}; models in {out}")
    return 0
def cmd_benchmark(args) -> int:
    """``maglev benchmark``: run it, print the summary and the files it wrote (``OUTPUT_FILES`` written by this run:
    j_over_oracle.png only with the ceiling; a file left in --out by an earlier run is not listed)."""
    from ..benchmark import run_benchmark
    from ..benchmark.run import OUTPUT_FILES

    started = time.time() - 1.0  # a margin for file systems with coarse modification times
    with_shipped = True if getattr(args, "with_shipped", False) else None
    out = run_benchmark(args.out, quick=args.quick, models=args.model, n_seeds=args.seeds,
                        sweeps=getattr(args, "sweep", None) or [], with_shipped=with_shipped,
                        progress=not getattr(args, "no_progress", False),
                        bootstrap_reps=getattr(args, "bootstrap_reps", None), task=getattr(args, "task", "smooth"),
                        reuse=getattr(args, "reuse", None))
    print((out / "summary.md").read_text())
    written = [name for name in OUTPUT_FILES if (out / name).is_file() and (out / name).stat().st_mtime >= started]
    print(f"wrote {', '.join(written)} to {out}")
    return 0


def cmd_distill(args) -> int:
    """``maglev distill``: the settings checked (``DistillConfig``), then the recipe; prints where the model is."""
    from ..training.distill import DistillConfig, distill

    cfg = DistillConfig(seed=args.seed, iterations=args.iterations, speeds_per_vehicle=args.speeds_per_vehicle,
                        scale=args.scale, epochs=args.epochs, learning_rate=args.lr,
                        teacher_effort=args.teacher_effort, beta_decay=args.beta_decay,
                        action_noise=args.action_noise, base=None if args.plain else "lqr",
                        anchor="gap-pid" if args.plain else "lqr", privileged_obs=not args.no_privileged,
                        randomize=args.randomize, task=args.task, select=args.select)
    distill(cfg, args.out)
    print(f"distilled model: {Path(args.out) / 'best_model.zip'}")
    return 0


def cmd_sweep(args) -> int:
    """``maglev sweep``: run (or join) the sweep; prints where its results are."""
    from ..sweep import cli_sweep

    return cli_sweep(args)
