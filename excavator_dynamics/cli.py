"""`excavator`: the command line. Each subcommand imports what it needs when it runs."""
from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .conventions import ACTUATIONS, FOUNDATIONS, MACHINE_NAMES, SOIL_RESISTANCES
from .errors import ExcavatorError


def _model_args(p: argparse.ArgumentParser, default: str = 'paper') -> None:
    which = p.add_mutually_exclusive_group()
    which.add_argument('--model', metavar='YAML', help=f'model file (default: the packaged machine {default})')
    which.add_argument('--machine', choices=MACHINE_NAMES,
                       help=f'a packaged machine (docs/machines.md; default: {default})')


def _write_table_and_plot(result: Any, out: Path, stem: str, write_csv: Callable[[Any, Path], None],
                          plot: Callable[[Any, Path], None]) -> None:
    """Write ``out/stem.csv`` and, where matplotlib is installed, ``out/stem.png``; say what was written."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(result, out / f'{stem}.csv')
    print(f'wrote {out / f"{stem}.csv"}')
    try:
        plot(result, out / f'{stem}.png')
        print(f'wrote {out / f"{stem}.png"}')
    except ImportError:
        print('matplotlib is not installed (pip install excavator_dynamics[plot]): no PNG')


def cmd_paper(args: argparse.Namespace) -> int:
    from .dynamics.model import load_model
    from .sim import paper

    result = paper.run(load_model(args.model, machine=args.machine), samples=args.samples)
    _write_table_and_plot(result, Path(args.out), 'paper_example', paper.write_csv, paper.plot)
    f = result.cylinder_forces_n / 1e3
    for c, name in enumerate(('HC1 boom', 'HC2 arm', 'HC3 bucket')):
        print(f'  {name:10s}: {f[0, c]:8.2f} kN at t = 0, range [{f[:, c].min():8.2f}, {f[:, c].max():8.2f}] kN')
    return 0


def cmd_urdf(args: argparse.Namespace) -> int:
    from .dynamics.model import load_model

    text = load_model(args.model, machine=args.machine).to_urdf()
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    if args.flood:
        print(bench.format_flood_bench(bench.bench_flood(args.duration_s, cpu_load=args.cpu_load)))
        return 0
    if args.node and args.sensors:
        print(bench.format_sensor_bench(bench.bench_node_sensors(foundation=args.foundation)))
        return 0
    if args.node:
        print(bench.format_node_bench(bench.bench_node(args.duration_s, foundation=args.foundation)))
        print(bench.format_recording_bench(bench.bench_node_recording(foundation=args.foundation)))
        print(bench.format_sensor_bench(bench.bench_node_sensors(foundation=args.foundation)))
        return 0
    bench.main(rate_hz=args.rate_hz, threads=args.threads)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sim import sweep

    if args.parquet and importlib.util.find_spec('pyarrow') is None:     # before the cases run, not after
        raise ExcavatorError('sweep --parquet needs pyarrow: pip install "excavator_dynamics[parquet]"')
    spec = sweep.load_spec(args.spec)
    rows = sweep.run_sweep(spec, engine=args.engine, threads=args.threads, scheduler=args.scheduler,
                           workers=args.workers)
    out = Path(args.out)
    table = sweep.write_table(rows, out / ('sweep.parquet' if args.parquet else 'sweep.csv'))
    print(f'{len(rows)} rows ({len(sweep.expand_cases(spec))} cases): wrote {table}')
    try:
        names = [n for n in rows[0] if n.split('.', 1)[0] in sweep.SECTIONS]
        print(f'wrote {sweep.plot(rows, names, out / "sweep.png")}')
    except ImportError:
        print('matplotlib is not installed (pip install excavator_dynamics[plot]): no PNG')
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .ros.demo import bound_for, run_demo, run_trajectory_demo

    bound_rad = bound_for(args.actuation) if args.bound_rad is None else args.bound_rad
    if not args.commander:
        if args.frequency_hz is not None:
            raise ExcavatorError('demo: --frequency-hz is the example commander\'s PD: add --commander')
        summary = run_trajectory_demo(real_time_factor=args.real_time_factor, foundation=args.foundation,
                                      soil_resistance=args.soil, actuation=args.actuation, bound_rad=bound_rad)
        return 0 if summary.within_bound else 1
    if args.actuation != 'force':
        raise ExcavatorError('demo: the example commander drives forces: --commander takes no --actuation hydraulic')
    summary = run_demo(real_time_factor=args.real_time_factor, foundation=args.foundation,
                       soil_resistance=args.soil, frequency_hz=args.frequency_hz or 3.0, bound_rad=bound_rad)
    return 0 if summary.within_bound else 1


def cmd_view(args: argparse.Namespace) -> int:
    try:
        from .view import sources
    except ImportError as exc:
        print(f'excavator view needs foxglove-sdk: pip install excavator_dynamics[view] ({exc})', file=sys.stderr)
        return 2
    taken = _port_taken(args.port)
    if taken:
        print(f'excavator view: {taken}: give another with --port', file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _interrupt)     # SIGTERM ends it as Ctrl-C does, at any moment: the server
    view = path = None                            # closed, the scenario's temporary folder removed, exit 0
    try:
        if args.ros:
            sources.follow_node(port=args.port)
            return 0
        path = Path(args.mcap) if args.mcap else sources.simulate_scenario(args.scenario)
        view, rec = sources.open_recording(path, port=args.port)
        print(f'serving {path} ({len(rec)} publications) on ws://127.0.0.1:{view.port}: in Foxglove, open '
              'connection > Foxglove WebSocket, and import the layout foxglove/excavator_layout.json (Ctrl-C ends)',
              flush=True)
        while True:
            sources.replay(view, rec, speed=args.speed)
            if args.once:
                return 0
    except KeyboardInterrupt:
        return 0
    finally:
        if view is not None:
            view.close()
        if path is not None and not args.mcap:   # the scenario's temporary recording
            shutil.rmtree(path.parent, ignore_errors=True)


def _interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _port_taken(port: int) -> str:
    """Why the viewer cannot serve on 127.0.0.1:``port`` (foxglove_bridge takes 8765 too), or ''."""
    import socket
    with socket.socket() as s:
        try:
            s.bind(('127.0.0.1', port))
        except OSError as exc:
            return f'port {port} on 127.0.0.1: {exc.strerror or exc}'
    return ''


def cmd_warm(args: argparse.Namespace) -> int:
    """Compile (or load from numba's cache) every kernel the node and the commander call, on two processes."""
    from .sim.warm import DEMO, job_names, warm

    if args.demo and args.jobs:
        raise ExcavatorError('warm: give jobs or --demo, not both')
    names = DEMO if args.demo else args.jobs or job_names()
    tty = sys.stdout.isatty()
    last = [0]

    def progress(done: int, total: int, running: str, elapsed_s: float) -> None:
        line = f'excavator warm: {done}/{total} jobs compiled, {elapsed_s:5.1f} s; compiling: {running}'
        if tty:
            print(f'\r{line:<110.110s}', end='', flush=True)
        elif done != last[0]:                          # a plain line per finished job
            print(line, flush=True)
        last[0] = done

    print(f'excavator warm: compiling the kernels of {len(names)} jobs on {args.workers} processes '
          '(numba; loaded from its cache when nothing changed)', flush=True)
    elapsed = warm(names, workers=args.workers, progress=progress)
    print(('\n' if tty else '') + f'excavator warm: kernels ready in {elapsed:.1f} s', flush=True)
    return 0


def cmd_envelope(args: argparse.Namespace) -> int:
    from .dynamics.model import load_model
    from .hydraulics import envelope as env_mod
    from .hydraulics import parse_hydraulics
    from .sim.cycle_times import cycle_times

    chosen = [(None, args.model)] if args.model else [(name, None) for name in
                                                      ([args.machine] if args.machine else MACHINE_NAMES)]
    for k, (machine, path) in enumerate(chosen):
        model = load_model(path, machine=machine)
        env = env_mod.envelope(model, parse_hydraulics(model.params))
        print(f'{"" if k == 0 else chr(10)}{"machine " + machine if machine else "model"} ({model.params.source}), '
              "against the published figures of its class (the model file's published: section):")
        print(env_mod.summary(env, env_mod.published(model), cycle_times(model)))
        stem = 'envelope' if len(chosen) == 1 else f'envelope_{machine}'
        _write_table_and_plot(env, Path(args.out), stem, env_mod.write_csv, env_mod.plot)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='excavator', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('paper', help="the paper's Section 5 digging example: CSV (and PNG) of Figs. 7-10")
    _model_args(p)
    p.add_argument('--out', default='out', help='output folder (default: out)')
    p.add_argument('--samples', type=int, default=301, help='time samples over 0-3 s (default: 301)')
    p.set_defaults(func=cmd_paper)
    p = sub.add_parser('urdf', help='the model as URDF (REP 103 frames)')
    _model_args(p)
    p.add_argument('--out', '-o', help='file to write (default: standard output)')
    p.set_defaults(func=cmd_urdf)
    p = sub.add_parser('envelope', help='working range (ISO 7135), digging forces at relief (ISO 6015) and cycle '
                                        'times against the published figures: text, CSV and PNG')
    _model_args(p, default='both packaged machines')
    p.add_argument('--out', default='out', help='output folder (default: out)')
    p.set_defaults(func=cmd_envelope)
    p = sub.add_parser('bench', help='print the speed of the dynamics (and with --node, of the ROS node)')
    p.add_argument('--rate-hz', type=float, default=1000.0, help='physics rate (default: 1000)')
    p.add_argument('--threads', type=int, default=2, help='rollouts and mujoco.rollout: threads (default: 2)')
    p.add_argument('--node', action='store_true', help='run the node 30 s in real time, then as fast as possible')
    p.add_argument('--sensors', action='store_true',
                   help="with --node: only the sensor set's cost (the node without and with sensors: issue 24)")
    p.add_argument('--flood', action='store_true',
                   help='the node under 5,600 malformed commands/s per command topic (--duration-s long)')
    p.add_argument('--cpu-load', type=int, default=0, metavar='N',
                   help='--flood: N CPU-bound processes beside the node and the flooder (default: 0)')
    p.add_argument('--duration-s', type=float, default=30.0,
                   help='--node, --flood: real-time run length (default: 30)')
    p.add_argument('--foundation', default='deformable', choices=FOUNDATIONS,
                   help='--node: the foundation (default: deformable)')
    p.set_defaults(func=cmd_bench)
    p = sub.add_parser('sweep', help='a grid or random sample of cases, each a batched rollout: one table and plots')
    p.add_argument('spec', help='the sweep spec (YAML, docs/sweep.md; example: config/sweep.yaml)')
    p.add_argument('--out', default='out', help='output folder (default: out)')
    p.add_argument('--parquet', action='store_true', help='write sweep.parquet (needs pyarrow) instead of sweep.csv')
    p.add_argument('--engine', default='local', choices=('local', 'dask'),
                   help='local: threads in this process (default); dask: tasks on a Dask cluster (extra "dask")')
    p.add_argument('--threads', type=int, help='local: threads (default: the cores available)')
    p.add_argument('--scheduler', help='dask: the address of a running scheduler (default: a LocalCluster)')
    p.add_argument('--workers', type=int, default=2, help='dask LocalCluster: worker processes (default: 2)')
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser('demo', help="the node driving the paper's digging cycle, sent as one JointTrajectory to "
                                    "excavator_controller (or with the example commander)")
    p.add_argument('--real-time-factor', type=float, default=1.0, help='1 = real time (default), 0 = lock-step')
    p.add_argument('--foundation', default='rigid', choices=FOUNDATIONS)
    p.add_argument('--soil', default='paper', choices=SOIL_RESISTANCES,
                   help="digging resistance (default: paper, the example's F_w(t))")
    p.add_argument('--bound-rad', type=float,
                   help='bound on every joint\'s max tracking error; beyond it the demo exits 1 (default: 5e-3; '
                        'hydraulic 0.7: the cycle asks the bucket\'s valve for more flow than it passes)')
    p.add_argument('--actuation', default='force', choices=ACTUATIONS, help='the sim\'s actuation (default: force)')
    p.add_argument('--commander', action='store_true',
                   help='drive the cycle with the example commander (ros/commander.py, forces) instead')
    p.add_argument('--frequency-hz', type=float, help="with --commander: its PD's frequency (default: 3)")
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser('view', help='the simulation in Foxglove (WebSocket on 127.0.0.1, no ROS needed)')
    source = p.add_mutually_exclusive_group()
    source.add_argument('--mcap', metavar='FILE', help='replay a recording')
    source.add_argument('--scenario', default='digging_cycle',
                        help='run a scenario offline and replay it (default: digging_cycle)')
    source.add_argument('--ros', action='store_true', help='follow a running excavator_sim node (rclpy)')
    p.add_argument('--port', type=int, default=8765, help='WebSocket port (default: 8765)')
    p.add_argument('--speed', type=float, default=1.0, help='replay speed, x sim time (default: 1)')
    p.add_argument('--once', action='store_true', help='replay once, then exit (default: loop)')
    p.set_defaults(func=cmd_view)


    p = sub.add_parser('warm', help="compile the numba kernels now (make setup does), so the node starts in seconds")
    p.add_argument('jobs', nargs='*', metavar='JOB',
                   help='terms/FOUNDATION, control or RESISTANCE/ACTUATION such as fee/force (default: all of '
                   'them)')
    p.add_argument('--demo', action='store_true',
                   help="only excavator demo's kernels and excavator_sim's defaults (what make setup compiles)")
    p.add_argument('--workers', type=int, default=2, help='processes compiling at once (default: 2)')
    p.set_defaults(func=cmd_warm)
    from .recording.bag_cli import add_subcommands
    add_subcommands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """``excavator``: every error of the package's own (:class:`~excavator_dynamics.errors.ExcavatorError`)
    in one line and exit 2; a reader that closes the pipe (``excavator bag info run.mcap | head``) ends it
    quietly."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ExcavatorError as exc:
        print(f'excavator: {exc}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no second error at exit's flush
        return 1


if __name__ == '__main__':
    sys.exit(main())
