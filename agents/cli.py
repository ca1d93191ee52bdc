"""The ``zennet`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agents.methods import family
from agents.progress import Progress
from agents.scenario import ScenarioError, apply_overrides, load
from designer.errors import ZennetError

EXIT_USAGE = 2


def _write_text(path: Path, text: str) -> None:
    """Write a run file whole (atomically); a failure names the file (a full disk, a read-only directory)."""
    from agents.files import write_text

    write_text(path, text)


def _fmt(x: object, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, (str, bool)):
        return str(x)
    return f"{x:.{digits}f}"


def _show(x: object) -> str:
    """A design figure: six significant digits."""
    return x if isinstance(x, str) else ("-" if x is None else f"{x:.6g}")


def design_table(doc: dict) -> str:
    """The short table printed by ``zennet design``: the method's rows (:mod:`agents.methods`)."""
    return _table_text([(label, _show(v)) for label, v in family(doc["method"]).rows(doc)])


def _table_text(rows: list[tuple[str, object]]) -> str:
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def cmd_design(args: argparse.Namespace) -> int:
    from agents.designs import run_design, write_design

    scenario = load(args.config)
    progress = Progress(verbose=args.verbose, quiet=args.quiet)
    doc = run_design(scenario, progress)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_design(out, doc)  # atomic: a crash never leaves a half-written design.json
    progress.clear()
    if not args.quiet:
        print(f"{scenario.name}: {scenario.graph.n} agents, {scenario.graph.topology}, {doc['method']}")
        print(design_table(doc))
        print(f"wrote {out}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    import contextlib

    from agents.figure_worker import FigureWorker

    with contextlib.ExitStack() as stack:  # the figure process first: its matplotlib import overlaps all the rest
        worker = None if args.no_figures else stack.enter_context(FigureWorker())
        result, outdir = _simulate(args, worker)
    if not args.quiet and args.sweep_delay is None:
        rows = [("converged", result["converged"]), ("settling time [s]", _fmt(result["settling_time"], 3)),
                ("cost J", _fmt(result["cost"], 2)), ("max |u|", _fmt(result["max_abs_u"], 3)),
                ("decay rate [1/s]", _fmt(result["decay_rate"], 4)), ("delay tau [s]", _fmt(result["tau"]))]
        if result["exact_margin"] is not None:
            rows.append(("exact delay margin [s]", _fmt(result["exact_margin"])))
        if "baseline_without_relative" in result:
            rows.append(("baseline (no relative info) J", _fmt(result["baseline_without_relative"]["cost"], 2)))
        rows.append(("simulation wall time [s]", _fmt(result["simulation_seconds"], 3)))
        print(_table_text(rows))
    if not args.quiet:
        print(f"wrote {outdir}")
    return 0


def _simulate(args: argparse.Namespace, worker) -> tuple[dict, Path]:
    """``zennet simulate``'s work, its figures drawn by ``worker`` (None: --no-figures)."""
    import time

    from agents import rerun_view, simulate

    scenario = apply_overrides(load(args.config), {"loss": args.loss, "jitter": jitter_override(args.jitter)})
    apply_overrides(scenario, {"duration": args.duration, "tau": args.tau})  # validates them
    outdir = Path(args.output or f"runs/{scenario.name}-sim-{time.strftime('%Y%m%d-%H%M%S')}")
    progress = Progress(quiet=args.quiet)
    mode = rerun_view.parse_mode(args.rerun)
    result = simulate.main(scenario, outdir, Path(args.design) if args.design else None, args.tau,
                           args.duration, args.sweep_delay, worker, progress, args.every_step)
    if mode.kind != "off" and args.sweep_delay is None:
        from agents.replay import replay_to_rerun

        replay_to_rerun(outdir, mode, outdir / "run.rrd")
    progress.clear()
    return result, outdir


def cmd_sweep(args: argparse.Namespace) -> int:
    from agents import rerun_view, sweep

    axes = [(a, getattr(args, a)) for a in sweep.AXES if getattr(args, a) is not None]
    if len(axes) > 1:
        raise ScenarioError("sweep: one axis per sweep; give one of --tau, --loss, --jitter")
    if not axes and not args.find_margin:
        raise ScenarioError("sweep: say what to sweep: --tau A:B:STEP, --loss A:B:STEP, --jitter A:B:STEP or --find-margin")
    if not 0 < args.tol < 1:
        raise ScenarioError(f"--tol: the bisection tolerance in seconds, in (0, 1), got {args.tol:g}")
    if args.jobs < 1 or args.jobs > 8:
        raise ScenarioError(f"--jobs: 1 to 8 points at once, got {args.jobs}")
    if args.jitter_kind not in ("uniform", "sinusoid"):
        raise ScenarioError(f"--jitter-kind: uniform or sinusoid, got {args.jitter_kind!r}")
    rerun_view.parse_mode(args.rerun)
    axis, text = axes[0] if axes else (None, None)
    spec = sweep.SweepSpec(Path(args.config), Path(args.output), axis,
                           sweep.parse_range(f"--{axis}", text) if axis else (), args.duration, args.rate,
                           args.agents, args.rerun, args.jobs, args.find_margin, args.tol, args.jitter_kind)
    load(args.config)  # a bad scenario: one line, before anything runs
    progress = Progress(quiet=args.quiet)
    doc = sweep.sweep(spec, progress)
    progress.clear()
    if not args.quiet:
        print(sweep_table(doc))
        print(f"wrote {spec.sweep_dir / 'sweep.json'} and {spec.sweep_dir / 'sweep.png'}")
    return 130 if doc.get("interrupted") else (0 if all(r["verified"] for r in doc["points"]) else 1)


def sweep_table(doc: dict) -> str:
    """The sweep's points and margins, as printed."""
    lines = [f"  {'value':>10}  {'converges':>9}  {'rate [1/s]':>10}  {'ref rate':>9}  {'cost':>10}  {'late':>5}  verified"]
    for r in sorted(doc["points"], key=lambda r: (r["axis"], r["value"])):
        lines.append(f"  {r['axis']}={r['value']:<8.5g}  {str(r['converged']):>9}  {_fmt(r['decay_rate']):>10}  "
                     f"{_fmt(r['reference']['decay_rate']):>9}  {_fmt(r['cost'], 1):>10}  {r['late_ticks']:>5}  "
                     f"{r['verified']}")
    rows = [("live margin [s]", _fmt(doc.get("live_margin"))), ("sampled-data margin [s]", _fmt(doc.get("sampled_data_margin"))),
            ("exact margin (continuous) [s]", _fmt(doc.get("exact_margin")))]
    rows += [(f"certified bound {k} [s]", _fmt(v)) for k, v in (doc.get("delay_bounds") or {}).items()]
    rows.append(("wall time [s]", _fmt(doc.get("wall_s"), 0)))
    return "\n".join(lines) + "\n" + _table_text(rows)


def cmd_router(args: argparse.Namespace) -> int:
    """A Zenoh router from the eclipse-zenoh wheel (mode "router"), until SIGTERM or Ctrl-C."""
    import time

    from zennet.session import NetworkConfig, install_signal_handlers, open_session

    install_signal_handlers()
    listen = tuple(args.listen or (() if args.config else ["tcp/127.0.0.1:7447"]))
    net = NetworkConfig("router", listen, tuple(args.connect or ()), args.config)
    with open_session(net) as session:
        where = ", ".join(listen) if listen else f"the endpoints of {args.config}"
        print(f"zennet router {session.info.zid()} listening on {where}", flush=True)
        try:
            while True:
                time.sleep(3600)
        except SystemExit:
            print("zennet router: stopped", flush=True)
    return 0


def jitter_override(text: str | None) -> dict | None:
    """``--jitter A[:KIND]`` as the override apply_overrides takes."""
    if text is None:
        return None
    amp, _, kind = text.partition(":")
    try:
        return {"amplitude": float(amp), "kind": kind or "uniform"}
    except ValueError as exc:
        raise ScenarioError(f"--jitter: give the amplitude in seconds, e.g. 0.03 or 0.03:sinusoid, got {text!r}") from exc


def _agent_list(text: str | None, n: int) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        ids = tuple(sorted({int(v) for v in text.split(",") if v.strip()}))
    except ValueError as exc:
        raise ScenarioError(f"--only-agents: give agent ids like 0,1,2, got {text!r}") from exc
    if not ids or ids[0] < 0 or ids[-1] >= n:
        raise ScenarioError(f"--only-agents: ids must be in 0..{n - 1}, got {text!r}")
    return ids


def cmd_launch(args: argparse.Namespace) -> int:
    import time

    from agents import rerun_view
    from agents.designs import load_design, run_design
    from agents.launch import LaunchOptions, launch
    from agents.verify import verify

    overrides = {k: v for k, v in (("duration", args.duration), ("tau", args.tau), ("agents", args.agents),
                                   ("rate_hz", args.rate), ("connect", args.network), ("loss", args.loss),
                                   ("jitter", jitter_override(args.jitter))) if v is not None}
    scenario = apply_overrides(load(args.config), overrides)
    rerun_view.parse_mode(args.rerun)  # a bad mode: one line, before anything starts
    only = _agent_list(args.only_agents, scenario.graph.n)
    if (only is not None or args.join) and not args.run_id:
        raise ScenarioError("--run-id: runs split across launchers need the same --run-id on each")
    rundir = Path(args.output or f"runs/{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}")
    progress = Progress(quiet=args.quiet)
    doc = load_design(Path(args.design), scenario).document if args.design else run_design(scenario, progress)
    opts = LaunchOptions(rerun=args.rerun, only_agents=only, join=args.join, run_id=args.run_id,
                         restart=args.restart_dead)
    info = launch(scenario, rundir, doc, progress, overrides, opts)
    progress.clear()
    _write_text(rundir / "launch.json", json.dumps(info, indent=2) + "\n")
    collected = info.get("collected")
    if args.join or (collected is not None and collected["missing"]):
        ok = not info["died"] and not info["interrupted"]
        if args.join:
            taken = info.get("collected_by_primary")
            print(f"wrote {rundir} (agents {list(info['local_agents'])}; "
                  + ("collected by the primary launcher, which verifies the run)" if taken else
                     "NOT collected by the primary launcher: copy agent-*.* there, then zennet replay RUN --verify)"))
            return 0 if ok else 1
        print(f"wrote {rundir} (agents {list(info['local_agents'])}); the files of agents {collected['missing']} "
              "did not arrive from their launchers" + "".join(f"; {k}: {v}" for k, v in collected["rejected"].items())
              + ": copy them here, then zennet replay RUN --verify")
        return 1
    report = {**verify(rundir), "launch": info}
    _write_text(rundir / "report.json", json.dumps(report, indent=2) + "\n")
    if rerun_view.parse_mode(args.rerun).kind != "off":
        from agents.replay import finish_live_view

        finish_live_view(rundir, report, info["run_id"])
    if not args.quiet:
        print(_report_table(report))
        print(f"wrote {rundir}")
    if info["interrupted"]:
        return 130
    return 0 if report["verified"] else 1


def _report_table(report: dict) -> str:
    d = report["delay_error_ms"]
    rows = [("converged", report["converged"]), ("settling time [s]", _fmt(report["settling_time"], 3)),
            ("cost J", _fmt(report["cost"], 2)),
            ("delay error p50/p99/max [ms]", f"{d['p50']:.3f} / {d['p99']:.3f} / {d['max']:.3f}"),
            ("late ticks", report["late_ticks"]), ("lost samples", report["lost_samples"]),
            ("fidelity (max deviation / spread)", _fmt(report["fidelity_deviation"])),
            ("continuous loop deviation / spread", _fmt(report.get("continuous_deviation")))]
    for i, loss in report["losses"].items():
        rows.append((f"agent {i} incomplete", f"{loss['ticks_logged']}/{loss['ticks_expected']} ticks, file "
                                              f"{loss['file']}"))
    viewer = (report.get("launch") or {}).get("viewer_exit_code")
    if viewer not in (None, 0):  # the view only: the checks rest on the MCAP files
        rows.append(("live view", f"the viewer exited with {viewer}: run.rrd may end early; "
                                  "zennet replay RUN --rerun save rebuilds the view"))
    rows.append(("verified", verdict_text(report)))
    return _table_text(rows)


def verdict_text(report: dict) -> str:
    """"True", or "False" with the checks that failed and those that could not be judged."""
    failed = [k for k, ok in report["checks"].items() if ok is False]
    unjudged = [k for k, ok in report["checks"].items() if ok is None]
    notes = ([f"failed: {', '.join(failed)}"] if failed else []) + ([f"not judged: {', '.join(unjudged)}"]
                                                                    if unjudged else [])
    return str(report["verified"]) + (f" ({'; '.join(notes)})" if notes else "")


def cmd_replay(args: argparse.Namespace) -> int:
    from agents import rerun_view

    rundir = Path(args.run)
    if not rundir.is_dir():
        raise ScenarioError(f"{rundir}: not a run directory")
    if not args.verify and args.rerun is None:
        raise ScenarioError("replay: say what to do: --verify, --rerun save|spawn|connect=URL, or both")
    code = 0
    if args.rerun is not None:
        mode = rerun_view.parse_mode(args.rerun)
        out = Path(args.output) if args.output else rundir / "replay.rrd"
        from agents.replay import replay_to_rerun

        rows = replay_to_rerun(rundir, mode, out, reference=args.reference)
        print(f"replayed {len(rows)} entities ({sum(rows.values())} rows) to {out if mode.kind != 'off' else 'nowhere'}")
    if args.verify:
        from agents.verify import verify

        if not (rundir / "scenario.toml").exists():
            raise ScenarioError(f"{rundir}: --verify needs a live run directory (no scenario.toml)")
        report = verify(rundir)
        launch_info = rundir / "launch.json"
        if launch_info.exists():
            report["launch"] = json.loads(launch_info.read_text())
        _write_text(rundir / "report.json", json.dumps(report, indent=2) + "\n")
        print(_report_table(report))
        code = 0 if report["verified"] else 1
    return code


#: where bench soak and bench peers read memory (Linux only)
PROC_STATUS = Path("/proc/self/status")


def cmd_bench(args: argparse.Namespace) -> int:
    from agents import bench, rerun_view

    if args.suite in ("soak", "peers") and not PROC_STATUS.exists():
        raise ScenarioError(f"bench {args.suite} reads the processes' memory from /proc/<pid>/status, which "
                            "this system does not have: run it on Linux")
    if args.rerun is not None:
        if args.suite != "soak":
            raise ScenarioError(f"--rerun: only the soak suite has a live view; drop it for {args.suite}")
        rerun_view.parse_mode(args.rerun)
    if args.duration is not None:
        from agents.bench.soak import MIN_DURATION_S, MIN_WINDOW_S, WARM_UP_S

        if args.suite != "soak":
            raise ScenarioError(f"--duration: only the soak suite runs for a chosen time; drop it for {args.suite}")
        if not args.duration >= MIN_DURATION_S:
            raise ScenarioError(f"--duration {args.duration:g}: give at least {MIN_DURATION_S:g} s (a kill comes "
                                f"every 30 s; the memory verdict needs {WARM_UP_S + MIN_WINDOW_S:g} s)")
    return bench.main(args)


def _run_parser(sub, name: str, help_text: str, default_dir: str, func) -> argparse.ArgumentParser:
    """The arguments shared by the commands that run a scenario (simulate, launch)."""
    p = sub.add_parser(name, help=help_text)
    p.add_argument("config", help="scenario file (TOML)")
    p.add_argument("-o", "--output", default=None, help=f"output directory (default {default_dir})")
    p.add_argument("--design", default=None, help="use this design.json instead of designing")
    p.add_argument("--duration", type=float, default=None, help="override run.duration (s)")
    p.add_argument("--tau", type=float, default=None, help="override [delay] with a fixed delay (s)")
    p.add_argument("--loss", type=float, default=None, metavar="P", help="override [delay] loss (a probability)")
    p.add_argument("--jitter", default=None, metavar="A[:KIND]",
                   help="a delay of the scenario's mean varying by +-A s: uniform (default) or sinusoid")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="zennet", description="Design and emulate delayed multi-agent control.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("design", help="compute gains, cost bounds, certified delay bounds and exact margins")
    p.add_argument("config", help="scenario file (TOML)")
    p.add_argument("-o", "--output", default="design.json", help="where to write design.json")
    p.add_argument("-v", "--verbose", action="store_true", help="log every bisection step")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=cmd_design)
    s = _run_parser(sub, "simulate", "offline reference simulation: MCAP, summary.json and figures",
                    "runs/<name>-sim-<time>", cmd_simulate)
    s.add_argument("--sweep-delay", default=None, metavar="START:STOP:STEP",
                   help="cost J against fixed delays (Fig. 3.22) instead of one run")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument("--every-step", action="store_true",
                   help="write every integration step to trajectory.mcap (default: the live run's tick grid)")
    s.add_argument("--rerun", default="off", metavar="MODE",
                   help="the run's Rerun view, as launch draws it: off (default), save (OUTDIR/run.rrd), spawn, connect=URL")
    la = _run_parser(sub, "launch", "run the scenario live: one process per agent over Zenoh, then verify",
                     "runs/<name>-<time>", cmd_launch)
    la.add_argument("--agents", type=int, default=None, help="override graph.n (named topologies, random initial states)")
    la.add_argument("--rate", type=float, default=None, metavar="HZ", help="override run.rate_hz (ticks per second)")
    la.add_argument("--rerun", default="save", metavar="MODE",
                    help="live view: save (run.rrd, default), spawn (local viewer), connect=URL, off")
    la.add_argument("--only-agents", default=None, metavar="IDS",
                    help="run only these agents here, e.g. 0,1 (the rest on other machines)")
    la.add_argument("--restart-dead", action="store_true",
                    help="restart an agent that dies mid-run; it rejoins and the replay marks the gap")
    la.add_argument("--join", action="store_true", help="another launcher publishes t0 and records the wire")
    la.add_argument("--run-id", default=None, help="the run's id, the same on every launcher of a split run")
    la.add_argument("--network", default=None, metavar="ENDPOINT",
                    help="connect every process as a client to this Zenoh router, e.g. tcp/192.0.2.1:7447")
    rp = sub.add_parser("replay", help="verify a run directory, or send its MCAP files to Rerun")
    rp.add_argument("run", help="run directory (zennet launch or zennet simulate)")
    rp.add_argument("--verify", action="store_true", help="re-execute and check the run (report.json)")
    rp.add_argument("--rerun", default=None, metavar="MODE", help="save (RUN/replay.rrd), spawn or connect=URL")
    rp.add_argument("-o", "--output", default=None, help="the .rrd file for --rerun save (default RUN/replay.rrd)")
    rp.add_argument("--reference", action="store_true",
                    help="with --rerun: the reference simulator's paths, faint, under the run's")
    rp.set_defaults(func=cmd_replay)
    sw = sub.add_parser("sweep", help="live runs along one axis (delay, loss, jitter), or the live margin, beside the theory")
    sw.add_argument("config", help="scenario file (TOML)")
    sw.add_argument("-o", "--output", required=True, metavar="SWEEPDIR", help="the sweep's directory (resumable)")
    sw.add_argument("--tau", default=None, metavar="A:B:STEP", help="fixed delays (s)")
    sw.add_argument("--loss", default=None, metavar="A:B:STEP", help="sample loss probabilities, at the scenario's delay")
    sw.add_argument("--jitter", default=None, metavar="A:B:STEP", help="delay jitter amplitudes (s) around its mean")
    sw.add_argument("--jitter-kind", default="uniform", help="uniform (default) or sinusoid")
    sw.add_argument("--find-margin", action="store_true", help="bisect on live runs for the delay where convergence stops")
    sw.add_argument("--tol", type=float, default=0.002, help="the bisection's tolerance (s, default 0.002)")
    sw.add_argument("--duration", type=float, default=None, help="each run's length (s; --find-margin: 30 by default)")
    sw.add_argument("--rate", type=float, default=None, metavar="HZ", help="override run.rate_hz")
    sw.add_argument("--agents", type=int, default=None, help="override graph.n (named topologies)")
    sw.add_argument("--rerun", default="off", metavar="MODE", help="each run's view (default off)")
    sw.add_argument("--jobs", type=int, default=1, help="points run at once (default 1; each loads the CPU)")
    sw.add_argument("-q", "--quiet", action="store_true")
    sw.set_defaults(func=cmd_sweep)
    r = sub.add_parser("router", help="run a Zenoh router for setups across hosts and subnets")
    r.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (default tcp/127.0.0.1:7447); repeatable")
    r.add_argument("--connect", action="append", metavar="ENDPOINT", help="another router to connect to")
    r.add_argument("--config", default=None, help="a raw Zenoh config file (JSON5) instead")
    r.set_defaults(func=cmd_router)
    b = sub.add_parser("bench", help="benchmarks, printed as a table and written as JSON")
    b.add_argument("suite", choices=["designer", "network", "emulation", "soak", "peers"], help="which benchmark")
    b.add_argument("-o", "--output", default=None, help="JSON file (default bench-<suite>.json)")
    b.add_argument("--quick", action="store_true", help="a shorter run (fewer sizes)")
    b.add_argument("--rerun", default=None, metavar="MODE",
                   help="soak only: the live view, save (default) or off (no viewer process)")
    b.add_argument("--duration", type=float, default=None, metavar="S",
                   help="soak only: run for S seconds (default 600, --quick 120), e.g. 1800 to see where memory levels off")
    b.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ZennetError as exc:  # every error zennet reports: one line, its label and exit code
        print(f"zennet: {exc.label}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("zennet: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a read-only directory: one line, the files so far are kept
        where = f"cannot write {exc.filename}: " if exc.filename else ""
        print(f"zennet: error: {where}{exc.strerror or exc} (the run's other files are kept)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
