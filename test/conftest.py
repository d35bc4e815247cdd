"""Test set-up: DDS on loopback and a ROS domain id per test, before anything imports rclpy.

Domain ids come from $EXCAVATOR_TEST_DOMAINS (``lo-hi``, default 20-39), one per test (the ``ros_domain_id``
fixture, which the harness also draws from), starting at an offset from the process id so that two runs at
once rarely meet; under pytest-xdist (``-n N``) each worker draws from its own share of the range, so the
workers never meet. The harness (excavator_dynamics.testing) forces the same environment itself.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from typing import TypeVar

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_LOCALHOST_ONLY'] = '1'
# ... and every socket on 127.0.0.1: the package's Fast DDS profile
# (excavator_dynamics.ros.process.use_loopback_profile)
_profile = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config', 'fastdds_loopback.xml')
os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = _profile     # Fast DDS 2 (Jazzy): the node moves it over
os.environ.setdefault('EXCAVATOR_TEST_DOMAINS', '20-39')
_lo, _hi = (int(v) for v in os.environ['EXCAVATOR_TEST_DOMAINS'].split('-'))
if 'PYTEST_XDIST_WORKER' in os.environ:      # pytest -n N: worker gw<i> takes the i-th of N equal shares
    _i, _count = int(os.environ['PYTEST_XDIST_WORKER'][2:]), int(os.environ['PYTEST_XDIST_WORKER_COUNT'])
    _share = (_hi - _lo + 1) // _count
    if _share < 1:
        raise RuntimeError(f'EXCAVATOR_TEST_DOMAINS={_lo}-{_hi}: fewer domains than the {_count} pytest workers')
    _lo, _hi = _lo + _i * _share, _lo + (_i + 1) * _share - 1
    os.environ['EXCAVATOR_TEST_DOMAINS'] = f'{_lo}-{_hi}'
os.environ['ROS_DOMAIN_ID'] = str(_lo)

import pytest  # noqa: E402

T = TypeVar('T')


def _wait_until(condition: Callable[[], T], *, timeout_s: float, what: str, poll_s: float = 0.02) -> T:
    """Call ``condition()`` every ``poll_s`` until it returns something true, and return that; fail the test
    with ``timed out after N s waiting for <what>`` once ``timeout_s`` of wall time pass without it."""
    deadline = time.monotonic() + timeout_s
    while not (value := condition()):
        left = deadline - time.monotonic()
        if left <= 0:
            pytest.fail(f'timed out after {timeout_s:g} s waiting for {what}')
        time.sleep(min(poll_s, left))
    return value


@pytest.fixture(scope='module')
def model():
    """The packaged model (the paper's machine, rigid foundation), one per test module; a module that needs
    others (both foundations) defines its own ``model`` fixture."""
    from excavator_dynamics import load_model
    return load_model()


@pytest.fixture
def wait_until() -> Callable[..., object]:
    """``wait_until(condition, timeout_s=..., what=...)``: every wait of a test that has no harness to wait
    with (files growing, processes starting): a condition with a deadline whose expiry fails the test
    naming what it waited for. The harness's own waits are :meth:`SimHarness.wait_for`."""
    return _wait_until


@pytest.fixture(autouse=True)
def ros_domain_id() -> int:
    """A ROS domain id of this test's own, set as $ROS_DOMAIN_ID while the test runs (autouse)."""
    from excavator_dynamics.testing import next_domain_id
    domain = next_domain_id()
    old = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    yield domain
    if old is not None:
        os.environ['ROS_DOMAIN_ID'] = old


@pytest.fixture
def busy_core() -> subprocess.Popen:
    """A CPU-bound child process at normal priority for the length of the test (killed at its end, whatever
    happens): the other core of a 2-core machine busy, as when other work runs beside the suite."""
    proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()


@pytest.fixture
def mount_tmpfs():
    """``mount(path, options) -> bool``: a tmpfs at ``path`` if this process may mount one (root in a
    container), unmounted after the test; False where it may not (the test then skips or falls back)."""
    mounted = []

    def mount(path, options: str) -> bool:
        try:
            ok = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(path)],
                                capture_output=True).returncode == 0
        except OSError:
            ok = False
        if ok:
            mounted.append(path)
        return ok
    yield mount
    for path in reversed(mounted):
        subprocess.run(['umount', '--lazy', str(path)], check=False)   # a file the test's node left open: detached now
