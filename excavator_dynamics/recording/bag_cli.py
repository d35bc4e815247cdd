"""The command line of the bag tools (:mod:`excavator_dynamics.recording.bag`), registered on ``excavator``::

    excavator bag info FILE
    excavator bag export FILE --csv DIR
    excavator bag plot FILE -o out.png
    excavator bag replay FILE
    excavator bag recover FILE -o fixed.mcap
    excavator simulate --scenario NAME --out run.mcap

Registering them imports nothing but argparse; each command imports the bag tools when it runs. (Importing
them to build the parser cost every ``excavator`` call, ``--help`` and an argument error included, 1.2 s:
the tools load the model, scipy and numba.)
"""
from __future__ import annotations

import argparse
import sys
from typing import Any


def _cmd_info(args: argparse.Namespace) -> int:
    from excavator_dynamics.recording.load import info
    print(info(args.file))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from excavator_dynamics.recording.export import export_csv
    for p in export_csv(args.file, args.csv):
        print(p)
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from excavator_dynamics.recording.export import plot
    print(plot(args.file, args.output))
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from excavator_dynamics.recording.replay import replay
    result = replay(args.file, verbose=True)
    print(result)
    return 0 if max(result.state_deviation, result.sensor_max_deviation) <= args.tolerance else 1


def _cmd_recover(args: argparse.Namespace) -> int:
    from excavator_dynamics.recording.replay import recover
    n = recover(args.file, args.output)
    print(f'{args.output}: {n} messages')
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from excavator_dynamics.recording.runs import simulate
    path = simulate(args.scenario, args.out, progress=None if args.progress is None else args.progress,
                    scenarios_path=args.scenarios, duration_s=args.duration)
    print(path)
    return 0


def _guard(func: Any) -> Any:
    """A subcommand whose user errors (a bad file, scenario or output path; a full disk) print one line and
    exit with 2."""
    def run(args: argparse.Namespace) -> int:
        from excavator_dynamics.recording.reader import BagError
        from excavator_dynamics.recording.recorder import RecorderError
        from excavator_dynamics.sim.scenarios import ScenarioError
        try:
            return int(func(args))
        except (BagError, RecorderError, ScenarioError) as exc:
            print(f'error: {exc}', file=sys.stderr)
        except OSError as exc:
            print(f'error: {exc.filename or ""}: {exc.strerror or exc}', file=sys.stderr)
        return 2
    return run


def add_subcommands(subparsers: Any) -> None:
    """Register ``bag info|export|plot|replay|recover`` and ``simulate`` on an argparse subparsers object.

    Each sub-parser sets ``func`` (``args.func(args) -> exit code``).
    """
    bag = subparsers.add_parser('bag', help='inspect, export, plot and replay recordings (MCAP)')
    sub = bag.add_subparsers(dest='bag_command', required=True)
    p = sub.add_parser('info', help='topics, types, counts, rates, duration')
    p.add_argument('file')
    p.set_defaults(func=_guard(_cmd_info))
    p = sub.add_parser('export', help='one flat CSV per topic')
    p.add_argument('file')
    p.add_argument('--csv', required=True, metavar='DIR', help='output directory')
    p.set_defaults(func=_guard(_cmd_export))
    p = sub.add_parser('plot', help='joint angles, cylinder forces, tip force, base motion, payload (PNG)')
    p.add_argument('file')
    p.add_argument('-o', '--output', required=True, help='PNG file')
    p.set_defaults(func=_guard(_cmd_plot))
    p = sub.add_parser('replay', help='re-run from the recorded initial state and commands; print deviations')
    p.add_argument('file')
    p.add_argument('--tolerance', type=float, default=1e-12,
                   help='exit 1 if a state signal or a sensor topic deviates more')
    p.set_defaults(func=_guard(_cmd_replay))
    p = sub.add_parser('recover', help='rewrite a file whose writer was killed into a finished one')
    p.add_argument('file')
    p.add_argument('-o', '--output', required=True)
    p.set_defaults(func=_guard(_cmd_recover))

    s = subparsers.add_parser('simulate', help='run a scenario offline (no ROS) and record it to MCAP')
    s.add_argument('--scenario', default='digging_cycle', help='a name in config/scenarios.yaml')
    s.add_argument('--out', required=True, help='the .mcap file to write')
    s.add_argument('--scenarios', default=None, help='another scenarios YAML file')
    s.add_argument('--duration', type=float, default=None, help='override the scenario duration (s)')
    g = s.add_mutually_exclusive_group()
    g.add_argument('--progress', dest='progress', action='store_true', default=None)
    g.add_argument('--no-progress', dest='progress', action='store_false')
    s.set_defaults(func=_guard(_cmd_simulate))
