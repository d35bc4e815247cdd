"""The bag tools, one import away: ``from excavator_dynamics import bag``, then ``bag.load(path)`` and the rest.

The pieces live in :mod:`~excavator_dynamics.recording.reader` (MCAP and CDR to numpy columns),
:mod:`~excavator_dynamics.recording.load` (``load``, ``info``), :mod:`~excavator_dynamics.recording.export`
(``export_csv``, ``plot``), :mod:`~excavator_dynamics.recording.replay` (``replay``, ``recover``) and
:mod:`~excavator_dynamics.recording.runs` (``simulate``). They read the files
:mod:`excavator_dynamics.recording.recorder` writes (and any ros2 MCAP file with the same topics); a file
whose writer was killed is read up to its last complete chunk, and :func:`recover` finishes it.

On the command line: ``excavator bag info|export|plot|replay|recover`` and ``excavator simulate``
(:mod:`~excavator_dynamics.recording.bag_cli`).
"""
from __future__ import annotations

from excavator_dynamics.recording.export import export_csv, plot
from excavator_dynamics.recording.fields import STATE_SIGNALS
from excavator_dynamics.recording.load import BagInfo, CommandSeries, Recording, TopicInfo, bench_load, info, load
from excavator_dynamics.recording.reader import BagError
from excavator_dynamics.recording.replay import ReplayResult, recover, replay
from excavator_dynamics.recording.runs import simulate

__all__ = [
    'STATE_SIGNALS', 'BagError', 'BagInfo', 'CommandSeries', 'Recording', 'ReplayResult', 'TopicInfo',
    'bench_load', 'export_csv', 'info', 'load', 'plot', 'recover', 'replay', 'simulate',
]
