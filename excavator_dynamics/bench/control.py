"""The control laws' cost per sample: the example commander's against ``excavator_controller``'s (issue 22).

What each node does for one joint state, without the executor and DDS (which cost the same for both): read
the JointState into arrays, run the law, build the command messages (and the controller its three
``~/state/*`` JointStates). The states are the paper's digging cycle sampled at the demo's 250 Hz, offset as
a tracking error would; the controller follows the cycle as one trajectory (quintic segments, the demo's).
No ROS is started; the message classes need the ROS wheels (without them, the laws alone are timed).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..dynamics.model import load_model
from .dynamics import bench_pinocchio
from .timing import _best_us

#: The demo's joint-state rate (Hz) and the cycle's length (s) the samples cover.
SAMPLE_RATE_HZ = 250.0


def _samples(reference: Any, rng: np.random.Generator) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(t_s, q, qd) along the cycle, 2e-3 rad and 1e-2 rad/s off the reference (a tracking error)."""
    times = np.arange(0.0, reference.duration_s, 1.0 / SAMPLE_RATE_HZ)
    return [(float(t), reference(t)[0] + rng.normal(0.0, 2e-3, 4), reference(t)[1] + rng.normal(0.0, 1e-2, 4))
            for t in times]


def _per_sample_us(step: Callable[[float, np.ndarray, np.ndarray], object],
                   samples: list[tuple[float, np.ndarray, np.ndarray]], repeats: int = 5) -> float:
    """The best of `repeats` means of ``step`` over the samples (µs a sample)."""
    def cycle() -> None:
        for t, q, qd in samples:
            step(t, q, qd)
    return _best_us(cycle, 1, repeats) / len(samples)


def bench_control(*, seed: int = 22) -> dict[str, float]:
    """µs a sample of each law, alone and with its messages, and pin.aba measured in the same run.

    Returns:
        ``commander_law_us``, ``controller_law_us`` (force), ``controller_hydraulic_law_us`` (through the
        valves); with the ROS message classes ``commander_us``, ``controller_us``, ``controller_hydraulic_us``
        (law and messages); ``samples``; ``pin_aba_us`` (nan without Pinocchio).
    """
    from ..sim.control import feedforward_pd, pd_gains
    from ..sim.joint_controller import TrajectoryController
    from ..sim.paper import REFERENCE
    from ..sim.trajectory import trajectory_from_reference

    model = load_model()
    samples = _samples(REFERENCE, np.random.default_rng(seed))
    gains = pd_gains(model, REFERENCE)
    limits = np.full(3, 1e9)

    def commander_law(t: float, q: np.ndarray, qd: np.ndarray) -> tuple[float, np.ndarray]:
        slew, cyl = feedforward_pd(model, t, q, qd, reference=REFERENCE, gains=gains)
        return slew, np.clip(cyl, -limits, limits)

    cores = {}
    for actuation in ('force', 'hydraulic'):
        core = TrajectoryController(model, actuation=actuation)
        core.follower.submit(trajectory_from_reference(REFERENCE), 0.0)
        core.update(0.0, samples[0][1], samples[0][2])
        cores[actuation] = core

    def controller_law(actuation: str) -> Callable[[float, np.ndarray, np.ndarray], Any]:
        core = cores[actuation]
        return lambda t, q, qd: core.update(t, q, qd)

    result = {'samples': float(len(samples)),
              'commander_law_us': _per_sample_us(commander_law, samples),
              'controller_law_us': _per_sample_us(controller_law('force'), samples),
              'controller_hydraulic_law_us': _per_sample_us(controller_law('hydraulic'), samples)}
    result.update(_with_messages(commander_law, cores, samples))
    result['pin_aba_us'] = bench_pinocchio(model) or float('nan')
    return result


def _with_messages(commander_law: Callable[[float, np.ndarray, np.ndarray], tuple[float, np.ndarray]],
                   cores: Mapping[str, Any], samples: list[tuple[float, np.ndarray, np.ndarray]]) -> dict[str, float]:
    """The laws with the messages each node reads and builds a sample (empty without the ROS wheels)."""
    try:
        from sensor_msgs.msg import JointState

        import msg_conversions as mc
        from msg_conversions.trajectory import joint_values_msg
    except ImportError:
        return {}
    from ..conventions import JOINT_NAMES

    names = list(JOINT_NAMES)
    state = JointState(name=names, position=[0.0] * 4, velocity=[0.0] * 4, effort=[0.0] * 4)
    forces_msg, states = mc.cylinder_forces_msg(np.zeros(3)), [JointState() for _ in range(3)]

    def read(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state.position, state.velocity = q.tolist(), qd.tolist()      # what arrives: lists of floats
        q_in, qd_in, _ = mc.joint_state_to_arrays(state, JOINT_NAMES)
        return q_in, qd_in

    def commander(t: float, q: np.ndarray, qd: np.ndarray) -> None:
        q, qd = read(q, qd)
        slew, cyl = commander_law(t, q, qd)
        mc.cylinder_forces_msg(cyl, msg=forces_msg)
        mc.slew_torque_msg(slew)

    def controller(actuation: str) -> Callable[[float, np.ndarray, np.ndarray], None]:
        core = cores[actuation]

        def sample(t: float, q: np.ndarray, qd: np.ndarray) -> None:
            q, qd = read(q, qd)
            cmd, ref = core.update(t, q, qd)
            if actuation == 'hydraulic':
                mc.valve_commands_msg(cmd.spools)
            else:
                mc.cylinder_forces_msg(cmd.cylinder_forces_n, msg=forces_msg)
                mc.slew_torque_msg(cmd.slew_torque_nm)
            t_ns = int(t * 1e9)
            joint_values_msg(names, t_ns, ref.positions_rad, ref.velocities_rad_s, msg=states[0])
            joint_values_msg(names, t_ns, q, qd, msg=states[1])
            joint_values_msg(names, t_ns, ref.positions_rad - q, ref.velocities_rad_s - qd, msg=states[2])
        return sample

    return {'commander_us': _per_sample_us(commander, samples),
            'controller_us': _per_sample_us(controller('force'), samples),
            'controller_hydraulic_us': _per_sample_us(controller('hydraulic'), samples)}


def format_control_bench(r: Mapping[str, float]) -> str:
    """Lines for :func:`bench_control`'s result: µs a sample and its ratio to pin.aba."""
    aba = r['pin_aba_us']

    def cell(key: str) -> str:
        if key not in r:
            return '   (no ROS message classes)'
        ratio = f' = {r[key] / aba:5.1f}x pin.aba' if np.isfinite(aba) else ''
        return f'{r[key]:7.1f} us{ratio}'

    lines = [f'  control laws, µs a sample over the digging cycle ({int(r["samples"])} samples at '
             f'{SAMPLE_RATE_HZ:g} Hz; no DDS); pin.aba {aba:.2f} us in this run']
    for name, key in (('example commander (force)', 'commander'), ('excavator_controller (force)', 'controller'),
                      ('excavator_controller (hydraulic)', 'controller_hydraulic')):
        lines.append(f'    {name:34s} law {cell(key + "_law_us")}; with its messages {cell(key + "_us")}')
    return '\n'.join(lines)
