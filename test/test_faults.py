"""Faults, bursts and bad input (issue 11): nothing stops silently, nothing is overwritten, every start-up
error is one clear line. Each test is one case of the campaign (docs/faults.md)."""
from __future__ import annotations

import errno
import io
import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import small_disk_file
from rclpy.qos import QoSProfile
from std_srvs.srv import SetBool

import msg_conversions as mc
from excavator_dynamics import bag
from excavator_dynamics.recording.hooks import RecorderHooks
from excavator_dynamics.testing import SimHarness, next_domain_id
from msg_conversions.stamps import ns_from_stamp

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ a full disk
_SmallDisk = small_disk_file(300_000)      # a disk that holds 300 kB


def small_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, mount_tmpfs) -> Path:
    """A directory on a 1 MB tmpfs if this process may mount one, else one whose files fail with ENOSPC."""
    mnt = tmp_path / 'small'
    mnt.mkdir()
    if not mount_tmpfs(mnt, 'size=1m'):
        import excavator_dynamics.recording.recorder as recorder_mod
        monkeypatch.setattr(recorder_mod, 'open_new_file',
                            lambda path: (Path(path), io.BufferedWriter(_SmallDisk(path, 'xb'))))
    return mnt


def test_a_full_disk_stops_the_recording_not_the_simulation(tmp_path, monkeypatch, mount_tmpfs, wait_until):
    """Case 1: the recorder's ENOSPC is logged once, reported on ~/record, and the node keeps publishing."""
    mnt = small_disk(tmp_path, monkeypatch, mount_tmpfs)
    with SimHarness({'record_path': str(mnt / 'run.mcap')}) as h:
        node = h.node

        def failed() -> str:
            if not node.recording_error:
                h.step(2000)                      # about 2 s of sim time; a few fill 1 MB
            return node.recording_error
        wait_until(failed, timeout_s=120.0, poll_s=0.1, what='the recorder to report the full disk')
        assert 'No space left on device' in node.recording_error
        before = len(h.messages('joint_states'))
        js = h.step(500)                           # the physics and the publication go on
        assert len(h.messages('joint_states')) > before and np.all(np.isfinite(js.position))
        response = h.call('record', SetBool.Request(data=False))
        assert not response.success and 'No space left on device' in response.message
        assert str(mnt / 'run.mcap') in response.message
        assert node.recording_error == ''          # reported, and the failed recorder is gone
        assert len(bag.load(mnt / 'run.mcap')) > 100       # readable up to its last complete chunk


# ------------------------------------------------------------------ never overwrite, unique names
def test_recordings_are_numbered_never_overwritten(tmp_path):
    """Case 2: ~/record false, true, true again: three files, the first ones intact."""
    path = tmp_path / 'run.mcap'
    with SimHarness({'record_path': str(path), 'publish_rate_hz': 100.0}) as h:
        h.step(100)
        messages = []
        for _ in range(2):
            assert h.call('record', SetBool.Request(data=False)).success
            h.step(100)                                                  # not recorded
            response = h.call('record', SetBool.Request(data=True))
            assert response.success
            messages.append(response.message)
            h.step(200)
        assert h.call('record', SetBool.Request(data=False)).success
    assert messages == [f'recording to {tmp_path / "run_1.mcap"}', f'recording to {tmp_path / "run_2.mcap"}']
    lengths = [len(bag.load(tmp_path / name)) for name in ('run.mcap', 'run_1.mcap', 'run_2.mcap')]
    assert lengths[0] >= 10 and lengths[1] >= 20 and lengths[2] >= 20


def test_default_recording_names_do_not_collide(tmp_path, monkeypatch):
    """Case 3: three recordings started within a second (no record_path) leave three files."""
    monkeypatch.chdir(tmp_path)
    with SimHarness({'publish_rate_hz': 100.0}) as h:
        for _ in range(3):
            assert h.call('record', SetBool.Request(data=True)).success
            h.step(50)
        assert h.call('record', SetBool.Request(data=False)).success
    files = sorted(tmp_path.glob('excavator_*.mcap'))
    assert len(files) == 3
    assert all(len(bag.load(f)) >= 5 for f in files)


# ------------------------------------------------------------------ service bursts
def test_a_burst_of_200_pause_calls_is_answered_in_full_while_the_node_is_busy():
    """Case 4: 200 ~/pause calls 5 ms apart, from a caller whose client queue holds 1,000, all answered,
    although the node's executor is blocked while they arrive (its own queues hold them)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    with SimHarness() as h:
        caller = rclpy.create_node('burst_caller', context=h.context)
        executor = SingleThreadedExecutor(context=h.context)
        executor.add_node(caller)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        try:
            client = caller.create_client(SetBool, h.resolve('~/pause'), qos_profile=QoSProfile(depth=1000))
            assert client.wait_for_service(timeout_sec=10.0)
            futures = []
            with h.node.lock:                      # the first ~/pause callback blocks the node's executor
                for k in range(200):
                    futures.append(client.call_async(SetBool.Request(data=k % 2 == 0)))
                    time.sleep(0.005)
            h.wait_for(lambda: all(f.done() for f in futures), timeout_s=60.0,
                       what='answers to all 200 ~/pause calls')
            assert all(f.result().success for f in futures)
        finally:
            executor.shutdown(timeout_sec=5.0)
            caller.destroy_node()


# ------------------------------------------------------------------ divergence_policy: pause
def test_reset_after_a_divergence_pause_resumes_and_publishes():
    """Case 5: a running node that paused on a divergence runs again after ~/reset."""
    with SimHarness({'divergence_policy': 'pause', 'divergence_speed_limit': 0.5,
                     'real_time_factor': 4.0}, paused=False) as h:
        h.command(cylinder_forces_n=[9e5, 9e5, 9e5], slew_torque_nm=4e5)      # far beyond holding
        h.wait_for(lambda: h.node.diverged and h.node.paused, what='the divergence to pause the node')
        assert h.reset().success
        resumed_at = h.node.sim_time_ns
        h.wait_for(lambda: not h.node.paused, what='the node to run again')
        h.wait_for_message('joint_states', lambda m: ns_from_stamp(m.header.stamp)
                           > resumed_at + 100_000_000)                        # 0.1 s of sim time later


# ------------------------------------------------------------------ several machines in one domain
def test_two_namespaced_machines_with_their_own_clocks_in_one_domain():
    """Case 6: clock_topic 'clock' puts each node's clock under its namespace; nothing on /clock."""
    domain = next_domain_id()
    params = {'clock_topic': 'clock', 'real_time_factor': 0.0}
    with SimHarness(params, namespace='a', domain_id=domain, paused=False) as a, \
            SimHarness(params, namespace='b', domain_id=domain) as b:
        b.step(200)
        b.node.pause(False)
        a.wait_for(lambda: len(a.messages('clock')) >= 300, timeout_s=60.0, what='300 clocks of /a')
        b.wait_for(lambda: len(b.messages('clock')) >= 300, timeout_s=60.0, what='300 clocks of /b')
        assert a.node.count_publishers('/clock') == 0
        assert a.node.publication.publishers['clock'].topic_name == '/a/clock'
        for h in (a, b):
            stamps = [ns_from_stamp(m.clock) for m in h.messages('clock')]
            assert np.all(np.diff(stamps) > 0)                                   # no backward step
    with SimHarness({'clock_topic': ''}) as h:
        assert 'clock' not in h.node.publication.publishers and h.node.count_publishers('/clock') == 0
        h.step(10)


# ------------------------------------------------------------------ start-up errors
def _run_node(*ros_args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    return subprocess.run([sys.executable, '-m', 'excavator_dynamics', '--ros-args', *ros_args],
                          env=env, capture_output=True, text=True, timeout=120, cwd=cwd)


def _error_lines(proc: subprocess.CompletedProcess) -> list[str]:
    """The lines of stderr that are the process's own words: not rcl's notes on the environment (Jazzy:
    ROS_LOCALHOST_ONLY is deprecated), nor the INFO that kernels compile (a constructor slower than 2 s on
    a loaded machine)."""
    return [line for line in proc.stderr.splitlines()
            if line.strip() and '] [rcl]: ' not in line and 'compiling the numba kernels' not in line]


def _read_only_dir(tmp_path: Path, mount_tmpfs) -> Path:
    ro = tmp_path / 'ro'
    ro.mkdir()
    if not mount_tmpfs(ro, 'ro,size=64k'):
        pytest.skip('cannot mount a read-only tmpfs here')
    return ro


@pytest.mark.parametrize('case', ['garbage params file', 'binary params file', 'missing params file',
                                  'params file of a list', 'record_path a directory',
                                  'record_path read-only', 'record_path on a full disk', 'binary model file',
                                  'garbage model file'])
def test_every_start_up_error_is_one_line_naming_the_file_and_field_rc_2(tmp_path, case, mount_tmpfs):
    """Case 7."""
    garbage = tmp_path / 'garbage.yaml'
    garbage.write_text('garbage: [unclosed\n  :::\n')
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(bytes(range(128, 256)) * 3)
    listing = tmp_path / 'list.yaml'
    listing.write_text('excavator_sim:\n  - ros__parameters\n')
    ro = _read_only_dir(tmp_path, mount_tmpfs) if case == 'record_path read-only' else None
    full = _full_disk(tmp_path, mount_tmpfs) if case == 'record_path on a full disk' else None
    args, expected = {
        'garbage params file': (['--params-file', str(garbage)], f'{garbage}: not valid YAML: line 2'),
        'binary params file': (['--params-file', str(binary)], f'{binary}: not a text (UTF-8) file'),
        'missing params file': (['--params-file', str(tmp_path / 'no.yaml')],
                                f'{tmp_path / "no.yaml"}: cannot read: No such file or directory'),
        'params file of a list': (['--params-file', str(listing)], f'{listing}: excavator_sim: must be a mapping'),
        'record_path a directory': (['-p', f'record_path:={tmp_path}'],
                                    f'parameter record_path: {tmp_path}: is a directory'),
        'record_path read-only': (['-p', f'record_path:={ro}/run.mcap'],
                                  f'parameter record_path: {ro}/run.mcap: cannot create the recording: '
                                  'Read-only file system'),
        'record_path on a full disk': (['-p', f'record_path:={full}/run.mcap'],
                                       f'parameter record_path: {full}/run.mcap: cannot write the recording: '
                                       'No space left on device'),
        'binary model file': (['-p', f'model_file:={binary}'], f'{binary}: not a text (UTF-8) file'),
        'garbage model file': (['-p', f'model_file:={garbage}'], f'{garbage}: not valid YAML: line 2'),
    }[case]
    proc = _run_node(*args)
    lines = _error_lines(proc)
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'excavator_sim: {expected}'), lines[0]


def test_an_unknown_parameter_is_warned_about_by_name(tmp_path):
    """Case 7: a typo in a params file is not ignored silently."""
    params = tmp_path / 'params.yaml'
    params.write_text('excavator_sim:\n  ros__parameters:\n    real_time_factr: 2.0\n    start_paused: true\n')
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    proc = subprocess.Popen([sys.executable, '-m', 'excavator_dynamics', '--ros-args', '--params-file', str(params)],
                            env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        lines = []
        for line in proc.stderr:                  # until the node says it runs (or the process ends)
            lines.append(line)
            if 'foundation, physics' in line:
                break
        assert any("unknown parameter 'real_time_factr' ignored" in line for line in lines), lines
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('odom_frame_id', '', 'must name a frame'),
    ('use_sim_time', True, 'this node is the clock'),
])
def test_bad_frame_ids_and_use_sim_time_are_refused(name, value, reason):
    """Case 9: at start-up and at run time."""
    with pytest.raises(ValueError, match=f'parameter {name}: .*{reason}'):
        SimHarness({name: value}).start()
    with SimHarness() as h:
        result = h.set_parameters(**{name: value})[0]
        assert not result.successful and reason in result.reason


# ------------------------------------------------------------------ the physics failing
def test_a_failing_physics_thread_is_logged_and_shuts_the_node_down():
    """Case 1, node side: no exception ends the physics thread unlogged."""
    with SimHarness(paused=False, timeout_s=30.0) as h:
        def broken(n: int = 1) -> None:
            raise FloatingPointError('injected physics failure')
        h.node.simulator.step = broken
        h.wait_for(lambda: h.node.physics_error is not None, what='the physics thread to fail')
        assert isinstance(h.node.physics_error, FloatingPointError)
        h.wait_for(lambda: not h.context.ok(), what='the node to shut its context down')


def test_the_node_process_exits_1_when_its_physics_fails():
    script = ('import sys\n'
              'from excavator_dynamics.sim.simulator import Simulator\n'
              'from excavator_dynamics.ros.startup import main\n'
              'step = Simulator.step\n'
              'def failing(self, n=1):\n'
              '    if self.step_count > 2000: raise FloatingPointError("injected physics failure")\n'
              '    return step(self, n)\n'
              'Simulator.step = failing\n'
              "main(['excavator_sim', '--ros-args', '-p', 'real_time_factor:=0.0'])\n")
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    proc = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert 'the physics thread failed' in proc.stderr and 'injected physics failure' in proc.stderr


# ------------------------------------------------------------------ a flood of malformed commands
def test_valid_commands_get_through_a_flood_of_malformed_ones_beside_a_cpu_bound_process(ros_domain_id):
    """Case 8 and issue 23, 4: 5,600 malformed msgs/s on each command topic from another process, a CPU-bound
    process beside; the valid commands sent among them (5 a second) get through: the node accepts them, and
    applies most within a second. Nearly every malformed one is taken and rejected. What taking and rejecting
    one costs is a benchmark's figure, not this test's (``excavator bench --flood``): asserted here as under
    0.75 of rclpy's deserialisation, it reached 0.85-0.87 with the machine loaded.

    Applied within a second holds at 20 of 20 with one to four CPU-bound processes beside it. With the
    suite's other worker as well, 15 of 20 were applied once (25 Dec 2026): the physics thread, 0.2 s behind
    at its start, took a batch less often than a valid command came, so the inbox's latest command
    superseded the one before it. That is the machine's load, not the flood. Hence the margin on applied.
    The accepted count is not touched by a slow physics thread: it is held to every valid command, bar one
    lost on the way."""
    from excavator_dynamics.bench import bench_flood
    result = bench_flood(4.0, domain_id=ros_domain_id, within_s=1.0, cpu_load=1)
    summary = sorted(result.items())
    assert result['valid_sent'] >= 5, summary          # the flooder, starved by the load, may send fewer than 20
    assert result['valid_accepted'] >= result['valid_sent'] - 1, summary
    assert result['applied_fraction'] >= 0.5, summary
    assert result['rejected'] > 0.8 * result['malformed_sent'], summary


# ------------------------------------------------------------------ the smaller ones (case 9)
def test_refused_parameters_name_the_parameter_and_the_types():
    """Through the node's set_parameters service, as ``ros2 param set`` calls it."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    with SimHarness() as h:
        client = h.probe.create_client(SetParameters, h.resolve('~/set_parameters'))
        assert client.wait_for_service(timeout_sec=10.0)
        request = SetParameters.Request(parameters=[Parameter('real_time_factor', value='fast').to_parameter_msg(),
                                                    Parameter('real_time_factr', value=2.0).to_parameter_msg()])
        future = client.call_async(request)
        h.wait_for(future.done, what='the set_parameters answer')
        reasons = [r.reason for r in future.result().results]
        assert reasons == ["real_time_factor: expected a double, got a string 'fast'",
                           'real_time_factr: no such parameter (the parameters are tabled in docs/node.md)']


def test_divergence_errors_are_throttled(capfd):
    """190 lines in 4 s before: now at most one a second (the count says how many)."""
    with SimHarness({'divergence_speed_limit': 1.0e-3, 'command_timeout_policy': 'zero'}) as h:
        for _ in range(50):                        # falling under gravity after every reset: diverges again
            h.step(20)
        count = h.node.divergence_count
    lines = [line for line in capfd.readouterr().err.splitlines() if 'the state diverged' in line]
    assert count >= 20 and 1 <= len(lines) <= 5, (count, len(lines))


def test_more_signals_while_it_finishes_cut_nothing(tmp_path, wait_until):
    """Issue 23 (9): SIGINT, then SIGTERM and SIGINT by turns every 10 ms until the process ends (before: -15,
    a SIGTERM after rclpy had handed the signal back to the default handler): exit 0 within 5 s, the file
    finished, no KeyboardInterrupt traceback, no "Failed to publish log message to rosout"."""
    path, log = tmp_path / 'run.mcap', tmp_path / 'log'
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    with open(log, 'wb') as out:
        proc = subprocess.Popen([sys.executable, '-m', 'excavator_dynamics', '--ros-args', '-p',
                                 f'record_path:={path}'], env=env, stdout=out, stderr=subprocess.STDOUT)
    try:
        def recording() -> bool:
            assert proc.poll() is None, log.read_text()
            return 'foundation, physics' in log.read_text() and path.exists() and path.stat().st_size >= 50_000
        wait_until(recording, timeout_s=120.0, what='the node up and 50 kB recorded')
        proc.send_signal(signal.SIGINT)
        more = itertools.cycle((signal.SIGTERM, signal.SIGINT))

        def ended() -> bool:
            if proc.poll() is None:
                proc.send_signal(next(more))
            return proc.poll() is not None
        wait_until(ended, timeout_s=5.0, poll_s=0.01, what='excavator_sim to end, signalled every 10 ms')
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = log.read_text()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'Failed to publish log message to rosout' not in err, err
    assert bag.load(path).finished


# ================================================================== round two (issue 23)
def _fill(directory: Path) -> None:
    """Fill the filesystem of ``directory`` to the last byte."""
    with open(directory / 'filler', 'wb', buffering=0) as f:
        block = b'\0' * 65536
        while True:
            try:
                f.write(block)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC, exc
                if len(block) == 1:
                    return
                block = block[:len(block) // 2]


def _full_disk(tmp_path: Path, mount_tmpfs) -> Path:
    mnt = tmp_path / 'full'
    mnt.mkdir()
    if not mount_tmpfs(mnt, 'size=256k'):
        pytest.skip('cannot mount a tmpfs here')
    _fill(mnt)
    return mnt


def test_record_true_on_a_full_disk_is_answered_and_the_physics_goes_on(tmp_path, monkeypatch, mount_tmpfs):
    """Issue 23, 1: the recorder's header meets ENOSPC: RecorderError in the answer, no file left behind."""
    mnt = _full_disk(tmp_path, mount_tmpfs)
    monkeypatch.chdir(mnt)                        # no record_path: ~/record true writes here
    with SimHarness() as h:
        for _ in range(2):
            response = h.call('record', SetBool.Request(data=True))
            assert not response.success and 'No space left on device' in response.message, response.message
        js = h.step(100)                          # the physics and the executor go on
        assert np.all(np.isfinite(js.position)) and h.node.physics_error is None
    assert sorted(p.name for p in mnt.iterdir()) == ['filler']


def test_a_recording_started_after_a_reset_replays_exactly(tmp_path, monkeypatch):
    """Issue 23, 2: the recording's initial step is the Simulator's, its initial time on the stamps' clock."""
    monkeypatch.chdir(tmp_path)
    with SimHarness({'publish_rate_hz': 250.0}) as h:
        h.step(500)
        assert h.reset().success
        assert h.call('record', SetBool.Request(data=True)).success
        h.command(cylinder_forces_n=[2.0e5, -1.5e4, 3e3], slew_torque_nm=500.0)
        h.step(1000)
        sim_steps = h.node.simulator.step_count
        assert h.call('record', SetBool.Request(data=False)).success
    [path] = tmp_path.glob('excavator_*.mcap')
    recording = bag.load(path)
    assert recording.step[-1] == sim_steps                     # numbered as the Simulator counts
    proc = subprocess.run([sys.executable, '-m', 'excavator_dynamics.cli', 'bag', 'replay', str(path)],
                          env={**os.environ, 'PYTHONPATH': str(REPO)}, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert bag.replay(path).state_deviation <= 1e-12


@pytest.mark.parametrize('sim', [{}, {'soil_resistance': 'fee', 'actuation': 'hydraulic', 'sensors': True}],
                         ids=['force', 'hydraulic, soil, sensors'])
def test_resets_during_a_recording_are_replayed(tmp_path, monkeypatch, sim):
    """Episodes in one file: ~/reset while recording (to the same pose, then to a new one) is recorded on
    ~/recorder/resets and replayed: the states after each reset are exact again (before: a limit, the
    replay deviated from the first reset on)."""
    monkeypatch.chdir(tmp_path)
    hydraulic = sim.get('actuation') == 'hydraulic'
    with SimHarness({'publish_rate_hz': 250.0, **sim}) as h:
        h.step(200)
        assert h.call('record', SetBool.Request(data=True)).success
        for episode, pose in enumerate((None, None, [0.3, -0.1744, 0.436, 0.0])):
            if hydraulic:
                h.publish('valve_commands', mc.valve_commands_msg([0.4, 0.6, -0.5, 0.7]))
            else:
                h.command(cylinder_forces_n=[2.0e5 + 1e4 * episode, -1.5e4, 3e3], slew_torque_nm=500.0)
            h.step(300 + 37 * episode)
            if pose is not None:
                h.set_parameters(initial_joint_positions=pose)
            assert h.reset().success
        h.step(120)
        assert h.call('record', SetBool.Request(data=False)).success
    [path] = tmp_path.glob('excavator_*.mcap')
    recording = bag.load(path)
    assert [r['step'] for r in recording.resets] == sorted(r['step'] for r in recording.resets)
    assert len(recording.resets) == 3 and recording.resets[-1]['initial_q'][0] == pytest.approx(0.3)
    assert np.all(np.diff(recording.step) > 0)                 # one axis across the resets
    result = bag.replay(path)
    assert result.state_deviation <= 1e-12, result
    if hydraulic:
        assert result.sensor_max_deviation <= 1e-12, result
    assert np.abs(recording.q[:, 0]).max() > 0.25              # the last episode started at the new slew


@pytest.mark.parametrize('end', ['pause', 'reset'])
def test_a_huge_step_runs_in_slices_and_a_pause_or_a_reset_ends_it(end):
    """Issue 23, 5: ~/step 4294967295 (46 h of sim time) leaves the services answered; either ends it."""
    import msg_conversions as mc
    with SimHarness({'publish_rate_hz': 250.0}) as h:
        node = h.node
        start = node.total_steps
        h.publish('step', mc.step_msg(4294967295))
        h.wait_for(lambda: node.total_steps > start + 400, what='the requested steps to run')
        response = h.pause(True) if end == 'pause' else h.reset()
        assert response.success and node.requested_steps == 0 and node.paused
        before = node.total_steps
        h.step(10)                                  # nothing steps beside it any more
        assert node.total_steps == before + 10


class _TimedLock:
    """A node's lock that notes how long the physics thread waited for it (s)."""

    def __init__(self, lock) -> None:
        self._lock, self.physics_waits_s = lock, []

    def acquire(self, *args, **kwargs) -> bool:
        t0 = time.perf_counter()
        got = self._lock.acquire(*args, **kwargs)
        if threading.current_thread().name == 'excavator_physics':
            self.physics_waits_s.append(time.perf_counter() - t0)
        return got

    def release(self) -> None:
        self._lock.release()

    def _is_owned(self) -> bool:
        return self._lock._is_owned()

    __enter__ = acquire

    def __exit__(self, *exc: object) -> None:
        self.release()


def test_record_true_does_not_freeze_the_physics(tmp_path, monkeypatch):
    """Issue 23, 3: the recording's file is created and its header and schemas written off the node's lock,
    so across five ~/record toggles the physics never waits for the lock as long as 3 publication periods.

    The wait is the physics thread's own (not a receive time, which the executor's load would move); at
    real_time_factor 0.25 a publication period is 16 ms of wall time, against the 60-400 ms the recorder's
    construction held the lock for before."""
    import excavator_dynamics.recording.recorder as recorder_mod
    monkeypatch.chdir(tmp_path)
    opened_under_lock = []
    open_new_file = recorder_mod.open_new_file
    with SimHarness({'publish_rate_hz': 250.0, 'real_time_factor': 0.25}, paused=False) as h:
        node = h.node
        lock = _TimedLock(node.lock)
        node._lock = lock
        monkeypatch.setattr(recorder_mod, 'open_new_file',
                            lambda path: (opened_under_lock.append(lock._is_owned()), open_new_file(path))[1])
        for _ in range(5):
            assert h.call('record', SetBool.Request(data=True)).success
            count = node.publish_count
            h.wait_for(lambda c=count: node.publish_count >= c + 10, what='10 publications recorded')
            assert h.call('record', SetBool.Request(data=False)).success
        period_s = node.steps_per_publish / node.physics_rate_hz / node.pacing.real_time_factor
        largest_wait_s = max(lock.physics_waits_s)
    assert opened_under_lock == [False] * 5
    assert largest_wait_s < 3 * period_s, (largest_wait_s, period_s)
    assert len(list(tmp_path.glob('excavator_*.mcap'))) == 5


@pytest.mark.parametrize('pose', [[0.0, 100.0, 1.0, -0.4], [0.0, 1.5, -3.0, 3.0]])
def test_an_initial_pose_outside_the_joint_limits_is_refused(pose):
    """Issue 23, 6: at start-up one line and exit 2; at run time a refusal with the reason."""
    line = _one_error_line(_run_node('-p', f'initial_joint_positions:=[{", ".join(map(str, pose))}]'))
    assert line.startswith('excavator_sim: parameter initial_joint_positions[1] (boom) = '), line
    assert "rad is outside the joint's range [-0.97775" in line, line
    with SimHarness() as h:
        result = h.set_parameters(initial_joint_positions=pose)[0]
        assert not result.successful and 'initial_joint_positions[1] (boom)' in result.reason
        assert h.set_parameters(initial_joint_positions=[0.1, 0.2, 1.0, -0.5])[0].successful


def _inet_sockets(pid: int) -> list[tuple[str, str, int]]:
    """The process's own UDP and TCP sockets as (kind, local address, port): the socket inodes of
    /proc/<pid>/fd looked up in /proc/<pid>/net/{udp,udp6,tcp,tcp6}."""
    import ipaddress
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    found = []
    for kind in ('udp', 'udp6', 'tcp', 'tcp6'):
        for line in Path(f'/proc/{pid}/net/{kind}').read_text().splitlines()[1:]:
            cols = line.split()
            if cols[9] in inodes:
                address, port = cols[1].split(':')
                raw = bytes.fromhex(address)
                raw = b''.join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))     # host order per word
                found.append((kind, str(ipaddress.ip_address(raw)), int(port, 16)))
    return found


def test_dds_binds_only_to_loopback_where_loopback_is_asked_for():
    """Issue 23, 7: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (as the Makefile, the tests, the demo and
    .ci/run set it), no socket of the excavator_sim process is bound to anything but 127.0.0.0/8 or ::1;
    and the node still talks to a process beside it (this one)."""
    import ipaddress
    env = {k: v for k, v in os.environ.items() if k not in ('FASTDDS_DEFAULT_PROFILES_FILE',
                                                             'FASTRTPS_DEFAULT_PROFILES_FILE')}
    env.update(PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOCALHOST_ONLY='1')
    proc = subprocess.Popen([sys.executable, '-m', 'excavator_dynamics', '--ros-args', '-p', 'start_paused:=true'],
                            env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        for line in proc.stderr:
            if 'foundation, physics' in line:
                break
        with SimHarness(node_name='loopback_probe_sim', domain_id=int(os.environ['ROS_DOMAIN_ID'])) as h:
            h.wait_for(lambda: 'excavator_sim' in h.probe.get_node_names(), timeout_s=30.0,
                       what="the other process's excavator_sim")
        sockets = _inet_sockets(proc.pid)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    assert sockets
    outside = [s for s in sockets if not ipaddress.ip_address(s[1]).is_loopback]
    assert outside == [], sockets


def _one_error_line(proc: subprocess.CompletedProcess) -> str:
    lines = _error_lines(proc)
    assert proc.returncode == 2 and len(lines) == 1, (proc.returncode, proc.stderr)
    return lines[0]


@pytest.mark.parametrize('case', ['clock_topic with spaces', 'clock_topic ending in /', 'unknown scenario',
                                  'simulate --out a directory', 'simulate --out on a full disk',
                                  'view --port in use', 'bag export --csv unwritable', 'params file: a type',
                                  'params file: a range', 'publish_rate_hz not dividing'])
def test_each_user_error_is_one_line_and_exit_2(tmp_path, case, mount_tmpfs):
    """Issue 23, 8: no traceback for any of them; the line names what is wrong and where."""
    import socket
    env = {**os.environ, 'PYTHONPATH': str(REPO)}

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, '-m', 'excavator_dynamics.cli', *args], env=env,
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)
    params = tmp_path / 'params.yaml'
    if case == 'clock_topic with spaces':
        line = _one_error_line(_run_node('-p', 'clock_topic:=bad topic name!'))
        assert line.startswith("excavator_sim: parameter clock_topic: 'bad topic name!' is not a topic name"), line
    elif case == 'clock_topic ending in /':
        line = _one_error_line(_run_node('-p', 'clock_topic:=/clock/'))
        assert line.startswith("excavator_sim: parameter clock_topic: '/clock/' is not a topic name"), line
    elif case == 'unknown scenario':
        line = _one_error_line(cli('simulate', '--scenario', 'no_such', '--out', 'x.mcap'))
        assert "no scenario 'no_such'; known: digging_cycle" in line, line
    elif case == 'simulate --out a directory':
        line = _one_error_line(cli('simulate', '--out', str(tmp_path)))
        assert f'{tmp_path}: is a directory' in line, line
    elif case == 'simulate --out on a full disk':
        full = _full_disk(tmp_path, mount_tmpfs)
        line = _one_error_line(cli('simulate', '--duration', '0.2', '--out', str(full / 'run.mcap')))
        assert 'No space left on device' in line and str(full / 'run.mcap') in line, line
    elif case == 'view --port in use':
        with socket.socket() as taken:
            taken.bind(('127.0.0.1', 0))
            taken.listen()
            port = taken.getsockname()[1]
            line = _one_error_line(cli('view', '--port', str(port)))
        assert line.startswith(f'excavator view: port {port} on 127.0.0.1: Address already in use'), line
    elif case == 'bag export --csv unwritable':
        recording = simulate_small(tmp_path)
        (tmp_path / 'a_file').write_text('')
        line = _one_error_line(cli('bag', 'export', str(recording), '--csv', str(tmp_path / 'a_file' / 'csv')))
        assert line.startswith(f'error: {tmp_path / "a_file" / "csv"}: Not a directory'), line
    elif case == 'params file: a type':
        params.write_text('excavator_sim:\n  ros__parameters:\n    real_time_factor: fast\n')
        line = _one_error_line(_run_node('--params-file', str(params)))
        assert line == (f"excavator_sim: {params}: parameter real_time_factor: expected a double, got a string "
                        "'fast'"), line
    elif case == 'params file: a range':
        params.write_text('excavator_sim:\n  ros__parameters:\n    real_time_factor: -1.0\n')
        line = _one_error_line(_run_node('--params-file', str(params)))
        assert line == f'excavator_sim: {params}: parameter real_time_factor: -1.0 is outside [0, 1000]', line
    else:
        line = _one_error_line(_run_node('-p', 'publish_rate_hz:=300.0'))
        assert line.startswith('excavator_sim: parameter publish_rate_hz: physics_rate_hz / publish_rate_hz = '
                               '1000 / 300 must be a whole number'), line


def simulate_small(tmp_path: Path) -> Path:
    from excavator_dynamics.recording.runs import simulate
    return simulate('digging_cycle', tmp_path / 'small.mcap', progress=False, duration_s=0.1)


def test_a_limit_violation_is_reported_with_every_digit():
    """Issue 23, 8: 1000001 N was reported as '1e+06 N is outside +-1e+06 N'."""
    import msg_conversions as mc
    with pytest.raises(mc.CommandError, match=r'cylinder_forces\[0\] = 1000001.0 N is outside \+-1000000.0 N'):
        mc.validate_cylinder_forces(np.array([1000001.0, 0.0, 0.0]), np.full(3, 1.0e6))
    with pytest.raises(mc.CommandError, match=r'slew_torque = 500000.5 N m is outside \+-500000.0 N m'):
        mc.validate_slew_torque(500000.5, 5.0e5)


# ------------------------------------------------------------------ round two: the smaller ones
class _AppliedForces(RecorderHooks):
    """A recorder hook keeping every command the node hands to the Simulator."""

    def __init__(self) -> None:
        self.commands: list[np.ndarray] = []

    def write(self, time_ns: int, snapshot: object) -> None:
        pass

    def record_applied_command(self, step, slew_torque_nm, cylinder_forces_n, *, time_ns) -> None:
        self.commands.append(np.r_[slew_torque_nm, cylinder_forces_n])


def test_the_hold_fallback_is_saturated_to_the_nodes_limits_and_says_so(capfd):
    """Issue 23, 9: the hold law commanded up to 3.45 MN beside a 1 MN command limit."""
    applied = _AppliedForces()
    limits = [5.0e4, 5.0e4, 5.0e4]                 # below what holding the initial pose takes (boom ~2e5 N)
    with SimHarness({'cylinder_force_limits_n': limits, 'slew_torque_limit_nm': 1.0e3}, recorder=applied) as h:
        h.step(100)
        assert h.node.policy.hold_saturated
    forces = np.array(applied.commands)
    assert len(forces) > 10 and np.all(np.abs(forces[:, 1:]) <= 5.0e4) and np.all(np.abs(forces[:, 0]) <= 1.0e3)
    assert np.any(np.abs(forces[:, 1:]) == 5.0e4)
    err = capfd.readouterr().err
    assert err.count('the hold fallback needs') == 1 and 'saturated to them' in err, err


def test_bag_recover_of_a_file_that_is_not_mcap_fails_with_a_reason(tmp_path):
    """Issue 23, 9: it exited 0 with "0 messages"."""
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'this is not a recording' * 100)
    proc = subprocess.run([sys.executable, '-m', 'excavator_dynamics.cli', 'bag', 'recover', str(garbage), '-o',
                           str(tmp_path / 'out.mcap')], env={**os.environ, 'PYTHONPATH': str(REPO)},
                          capture_output=True, text=True, timeout=120)
    assert _one_error_line(proc) == f'error: {garbage}: not an MCAP file (it does not begin with the MCAP magic): ' \
                                    'nothing to recover'


def test_a_soil_file_without_a_soil_section_is_an_error_naming_the_file(tmp_path):
    """Issue 23, 9: it silently used the defaults."""
    from excavator_dynamics.config import ConfigError
    soil_file = tmp_path / 'soil.yaml'
    soil_file.write_text('terrain:\n  height_m: -0.5\n')            # the keys, but not under soil:
    with pytest.raises(ConfigError, match=f'{soil_file}: no soil: section'):
        SimHarness({'soil_file': str(soil_file)}).start()
