"""The node records itself: `record_path`, the `~/record` service, and SIGTERM on the `excavator_sim` process."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from std_srvs.srv import SetBool

from excavator_dynamics import bag
from excavator_dynamics.testing import SimHarness
from msg_conversions.stamps import ns_from_stamp


def test_record_service_writes_a_file_that_reads_back_and_replays(tmp_path):
    path = tmp_path / 'service.mcap'
    with SimHarness({'publish_rate_hz': 100.0, 'record_path': str(path)}) as h:
        h.command(cylinder_forces_n=[1.8e5, -1.5e4, 3e3], slew_torque_nm=500.0)
        last = h.step(300)
        response = h.call('record', SetBool.Request(data=False))
        assert response.success and response.message == f'recording finished: {path}'
        h.step(100)                                         # not recorded
    recording = bag.load(path)
    assert recording.time_ns[-1] == ns_from_stamp(last.header.stamp)
    np.testing.assert_array_equal(recording.q[-1], last.position)
    assert bag.replay(path).state_deviation <= 1e-12


UP = 'foundation, physics'        # the node's info line once it is up


def _start_sim(run: Path, *params: str) -> subprocess.Popen:
    """``excavator_sim`` recording to ``run/run.mcap``, its output in ``run/log`` (a file: never a full pipe)."""
    with open(run / 'log', 'wb') as log:
        return subprocess.Popen([sys.executable, '-m', 'excavator_dynamics', '--ros-args',
                                 '-p', f'record_path:={run / "run.mcap"}', *params],
                                env=dict(os.environ), stdout=log, stderr=subprocess.STDOUT)


def _recording(run: Path, proc: subprocess.Popen, size: int):
    """True once the node is up and its recording holds ``size`` bytes; fails if the process ended first."""
    log = (run / 'log').read_text(errors='replace')
    if proc.poll() is not None:
        pytest.fail(f'excavator_sim ended with {proc.returncode} before recording:\n{log}')
    path = run / 'run.mcap'
    return UP in log and path.exists() and path.stat().st_size >= size


def _finished(path: Path) -> bool:
    """The MCAP file has its footer and its summary (mcap's own reader: it raises without a footer)."""
    with open(path, 'rb') as fh:
        return make_reader(fh).get_summary() is not None


def test_sigterm_finishes_the_nodes_recording(tmp_path, wait_until):
    path = tmp_path / 'run.mcap'
    proc = _start_sim(tmp_path, '-p', 'real_time_factor:=2.0')
    try:
        wait_until(lambda: _recording(tmp_path, proc, 200_000), timeout_s=120.0,
                   what='a recording of 200 kB')
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    with open(path, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count > 100     # finished: it has a summary
    assert len(bag.load(path)) > 10


def test_a_signal_at_any_moment_ends_the_node_within_5_s_its_recording_finished(tmp_path, busy_core, wait_until):
    """Issue 19: SIGINT or SIGTERM at seeded random delays from the process's start to its steady state, with
    the other core busy. Each try ends within 5 s of the signal, with exit code 0 once the node is up (before
    that the default handler's -2 or -15 is allowed), and every recording file it created reads back finished.
    The first try measures the start-up (up and 50 kB recorded); the others draw their delays within 1.25
    times it. Before the fix a signal in steady state left the executor waiting for good (rclpy wakes it before
    it shuts the context down), one try in three under load."""
    rng = np.random.default_rng(19)
    start_up_s = None
    ends = []
    for k in range(6):
        run = tmp_path / f'try{k}'
        run.mkdir()
        signum = (signal.SIGINT, signal.SIGTERM)[int(rng.integers(2))]
        t0 = time.monotonic()
        proc = _start_sim(run)
        try:
            if start_up_s is None:
                wait_until(lambda: _recording(run, proc, 50_000), timeout_s=120.0, what='a recording of 50 kB')
                start_up_s = delay_s = time.monotonic() - t0
            else:
                delay_s = float(rng.uniform(0.0, 1.25 * start_up_s))
                try:                             # until the signal is due: the process must not end first
                    rc = proc.wait(timeout=max(0.0, t0 + delay_s - time.monotonic()))
                    pytest.fail(f'try {k}: excavator_sim ended with {rc} before the signal:\n'
                                + (run / 'log').read_text(errors='replace'))
                except subprocess.TimeoutExpired:
                    pass
            was_up = UP in (run / 'log').read_text(errors='replace')
            proc.send_signal(signum)
            sent = time.monotonic()
            try:
                rc = proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pytest.fail(f'try {k}: {signal.Signals(signum).name} at {delay_s:.2f} s: still running 5 s later\n'
                            + (run / 'log').read_text(errors='replace'))
            ends.append(time.monotonic() - sent)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        name = signal.Signals(signum).name
        print(f'try {k}: {name} at {delay_s:.2f} s ({"up" if was_up else "starting"}): rc {rc}, '
              f'ended {ends[-1]:.2f} s later')
        log = (run / 'log').read_text(errors='replace')
        assert rc == 0 if was_up else rc in (0, -signum), f'try {k}: {name} at {delay_s:.2f} s: rc {rc}\n{log}'
        unfinished = [p.name for p in run.glob('*.mcap') if not _finished(p)]
        assert not unfinished, f'try {k}: {name} at {delay_s:.2f} s left {unfinished} unfinished\n{log}'
    print(f'start-up {start_up_s:.1f} s; longest end after the signal {max(ends):.2f} s')


def test_a_bad_model_file_stops_the_node_at_start_naming_the_field(tmp_path):
    bad = tmp_path / 'bad.yaml'
    from excavator_dynamics.config import config_dir
    bad.write_text((config_dir() / 'excavator.yaml').read_text().replace('mass_kg: 1566.0', 'mass_kg: -1566.0'))
    proc = subprocess.run([sys.executable, '-m', 'excavator_dynamics', '--ros-args', '-p', f'model_file:={bad}'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'bodies.boom.mass_kg: must be > 0, got -1566.0' in proc.stderr


def test_a_start_up_signal_that_a_library_swallowed_still_ends_the_start_up():
    """Issue 19: a SIGINT 0.33 s after the start, during the imports, met a library's ``except BaseException``
    and the node ran on. The handlers go in before the heavy imports (``import excavator_dynamics`` is light)
    and start-up's checkpoints re-raise a signal received. In a fresh interpreter: the handlers are its own."""
    code = ('import os, signal, sys\n'
            'import excavator_dynamics.ros.shutdown as shutdown\n'
            "assert 'numpy' not in sys.modules, 'the handlers must go in before the heavy imports'\n"
            'signals = shutdown.ShutdownSignals.install()\n'
            'assert shutdown.ShutdownSignals.install() is signals\n'
            'try:\n'
            '    os.kill(os.getpid(), signal.SIGINT)\n'
            'except BaseException:\n'
            '    pass                  # swallowed, as a bare except in an import would\n'
            'try:\n'
            '    signals.interrupt_if_received()\n'
            'except shutdown.StartupInterrupted as exc:\n'
            '    print(exc)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'SIGINT during start-up'


@pytest.mark.parametrize('signalled', [True, False])
def test_a_start_up_signal_an_extension_module_turned_into_an_import_error_ends_the_process_with_0(signalled):
    """CI, stop 27: a SIGINT 0.89 s after the start reached the handlers while scipy.optimize's HiGHS module
    initialised; the module turned the handler's StartupInterrupted into ``ImportError: initialization
    failed`` and the process ended with a traceback and exit code 1. An error caused by the signal's exception
    ends it as the signal does (0); the same error with no signal behind it still fails. The import is
    played by a stand-in for ``entry_points._run`` that does what a pybind11 module's initialisation does."""
    code = ('import os, signal\n'
            'import excavator_dynamics.ros.entry_points as entry_points\n'
            'def _run(module, program):\n'
            '    try:\n'
            f'        {"os.kill(os.getpid(), signal.SIGINT)" if signalled else "raise RuntimeError(module)"}\n'
            '    except BaseException as exc:\n'
            "        raise ImportError('initialization failed') from exc\n"
            'entry_points._run = _run\n'
            'entry_points.excavator_sim()\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    if signalled:
        assert out.returncode == 0 and not out.stderr, out.stderr
    else:
        assert out.returncode == 1 and 'ImportError: initialization failed' in out.stderr, out.stderr


def test_the_commander_against_a_sim_at_its_defaults_says_how_to_start_the_sim(tmp_path, wait_until):
    """Issue 22: ``excavator_sim`` then ``excavator_commander`` (the two-process path) failed with a 0.56 rad
    error and 519 of 701 commands saturated: the cycle starts at the paper's pose with its digging force,
    the node's defaults differ. Now the commander resets the sim to the cycle's start pose itself, and for a
    sim without the paper's digging force says in one line how to start it, exit 2. Two processes, the sim
    at a quarter of real time, so that the commander has four times the wall time for each sample: at real
    time the loop reached 0.011 rad beside two test suites and 0.129 rad (532 of 750 samples) in the suite's
    two workers beside a CPU-bound process (25 Dec); the verdict's bound has a margin too (0.05 rad, a tenth
    of the failure's error; 1.8e-3 idle), the demo holds the README's 5e-3."""
    bin_dir = Path(sys.executable).parent
    for params, expected in (((), 2), (('-p', 'soil_resistance:=paper'), 0)):
        run = tmp_path / f'rc{expected}'
        run.mkdir()
        sim = _start_sim(run, '-p', 'real_time_factor:=0.25', *params)
        try:
            wait_until(lambda: _recording(run, sim, 1), timeout_s=120.0, what='excavator_sim up')
            out = subprocess.run([str(bin_dir / 'excavator_commander'), '--ros-args', '-p', 'bound_rad:=0.05'],
                                 capture_output=True, text=True,
                                 timeout=120, env=dict(os.environ))
        finally:
            sim.send_signal(signal.SIGINT)
            sim.wait(timeout=30)
        assert out.returncode == expected, out.stdout + out.stderr
        if expected == 2:
            assert out.stderr.strip().splitlines()[-1] == (
                "excavator_commander: the sim runs soil_resistance 'fee', the cycle needs the paper's digging "
                'force: start it with excavator_sim --ros-args -p soil_resistance:=paper'), out.stderr
        else:
            assert 'within the bound 0.05 rad' in out.stdout, out.stdout
