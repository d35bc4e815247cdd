"""`excavator warm`: its jobs, and its progress on a terminal (one updating line) and in a log (a line a job)."""
from __future__ import annotations

import os
import pty
import subprocess
import sys

import pytest

from excavator_dynamics.sim.warm import DEMO, job_names, run_job

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WARM = [sys.executable, '-m', 'excavator_dynamics.cli', 'warm']
ENV = {**os.environ, 'PYTHONPATH': REPO}


def test_the_jobs_cover_every_configuration_and_refuse_an_unknown_one():
    names = job_names()
    assert names[:4] == ['terms/rigid', 'terms/deformable', 'control', 'sensors']
    assert sorted(names[4:]) == sorted(f'{r}/{a}' for r in ('none', 'fee', 'paper') for a in ('force', 'hydraulic'))
    assert names[4] == 'none/force'                       # the step every other one links in, first
    with pytest.raises(ValueError, match="unknown job 'sand/force'"):
        run_job('sand/force')


def test_the_set_up_compiles_the_demos_and_the_default_nodes_kernels():
    """``make setup`` runs ``excavator warm --demo``: the demos' configurations (run_trajectory_demo's and
    run_demo's defaults) and the node's (config/excavator_sim.yaml), so all start without compiling."""
    import inspect

    from excavator_dynamics.config import config_dir, read_yaml
    from excavator_dynamics.ros.demo import run_demo, run_trajectory_demo

    demos = [{k: v.default for k, v in inspect.signature(run).parameters.items()}
             for run in (run_trajectory_demo, run_demo)]
    node = read_yaml(config_dir() / 'excavator_sim.yaml')['/**/excavator_sim']['ros__parameters']
    for conf in (*demos, node):
        foundation, resistance, actuation = conf['foundation'], conf['soil_resistance'], conf.get('actuation', 'force')
        assert {f'terms/{foundation}', f'{resistance}/{actuation}'} <= set(DEMO), conf
    assert DEMO[:2] == ['terms/rigid', 'terms/deformable']       # the soil's step links both terms
    assert 'control' in DEMO and len(DEMO) == 5


def test_a_log_gets_a_plain_line_per_job_with_count_and_elapsed_time():
    out = subprocess.run([*WARM, 'none/force', 'control'], capture_output=True, text=True, env=ENV,
                         timeout=900)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert '\r' not in out.stdout
    assert lines[0].startswith('excavator warm: compiling the kernels of 2 jobs on 2 processes')
    done = [line for line in lines if ' jobs compiled, ' in line]
    assert [line.split(': ')[1].split()[0] for line in done] == ['1/2', '2/2'], lines
    assert all(' s; compiling: ' in line for line in done)
    assert lines[-1].startswith('excavator warm: kernels ready in ')


def test_a_terminal_gets_one_updating_line():
    """Through a pseudo-terminal: the progress rewrites one line (carriage returns, no newline between)."""
    pid, fd = pty.fork()
    if pid == 0:                                          # the child: warm on the terminal
        os.environ['PYTHONPATH'] = REPO
        os.execv(sys.executable, [*WARM, 'none/force', '--workers', '1'])
    chunks = []
    while True:
        try:
            data = os.read(fd, 4096)
        except OSError:                                   # the child has closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    _, status = os.waitpid(pid, 0)
    text = b''.join(chunks).decode().replace('\r\n', '\n')   # the terminal's own newline translation
    assert os.waitstatus_to_exitcode(status) == 0, text
    body = text.split('\n', 1)[1]                         # after the heading line
    progress, rest = body.split('\n', 1)
    assert progress.count('\r') >= 1 and '1/1 jobs compiled' in progress, text
    assert rest.strip().startswith('excavator warm: kernels ready in '), text


def test_a_job_waits_for_the_jobs_whose_kernels_it_links_in():
    """Both terms before anything else (every step links both); a step after the steps before it that it
    shares code with (the plain step, its actuation's, its soil's coupled step): no two processes compile the
    same kernel."""
    from excavator_dynamics.sim.warm import _prerequisites
    names = job_names()
    terms = {'terms/rigid', 'terms/deformable'}
    assert _prerequisites('terms/rigid', names) == set()
    assert _prerequisites('control', names) == terms
    assert _prerequisites('sensors', names) == terms
    assert _prerequisites('none/force', names) == terms
    assert _prerequisites('none/hydraulic', names) == terms | {'none/force'}
    assert _prerequisites('fee/force', names) == terms | {'none/force'}
    assert _prerequisites('fee/hydraulic', names) == terms | {'none/force', 'none/hydraulic', 'fee/force'}
    assert _prerequisites('paper/force', names) == terms | {'none/force', 'fee/force'}
    assert _prerequisites('fee/force', DEMO) == terms                                # DEMO has no plain step
    assert _prerequisites('paper/force', DEMO) == terms | {'fee/force'}
