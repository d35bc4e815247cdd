"""The sensor models (excavator_dynamics.sensors, docs/sensors.md): ideal IMUs equal finite differences of
their frames' poses, the noise's Allan deviation matches its figures, GNSS maps back through PROJ's inverse
and pymap3d, the configuration names a bad field, the same seed gives the same values."""
from __future__ import annotations

import numpy as np
import pytest

from excavator_dynamics import load_model
from excavator_dynamics.config import ConfigError
from excavator_dynamics.sensors import SensorSuite, load_sensors, parse_sensors
from excavator_dynamics.sensors.config import IMU_PRESETS
from excavator_dynamics.sensors.imu import ImuArray
from excavator_dynamics.sensors.noise import GM_PEAK_TAU, TriadErrors


def _trajectory(model, seed=1):
    """A smooth joint trajectory (sines), with its exact speeds and accelerations."""
    rng = np.random.default_rng(seed)
    n = model.dof
    q0 = model.state_from_joints()
    amp = 0.3 * rng.standard_normal(n)
    if n == 10:
        amp[:3] *= 0.05
        amp[3:6] *= 0.1
    w, ph = 0.8 + rng.random(n), rng.random(n)
    return (lambda t: q0 + amp * np.sin(w * t + ph), lambda t: amp * w * np.cos(w * t + ph),
            lambda t: -amp * w * w * np.sin(w * t + ph))


def _ideal_imus(model):
    cfg = parse_sensors({'imu': {'noise': False, 'mounts': {
        'platform': {'xyz_m': [0.6, 0.9, 1.2], 'rpy_rad': [0.1, -0.2, 0.3]},
        'boom': {'xyz_m': [1.0, 0.2, 0.3], 'rpy_rad': [0.0, 0.5, 0.0]},
        'arm': {'rpy_rad': [-0.3, 0.0, 1.0]}, 'bucket': {'xyz_m': [0.2, -0.3, -0.5]}}}}, model=model)
    return ImuArray(cfg.imu, model, np.random.SeedSequence(0))


@pytest.mark.parametrize('foundation', ['rigid', 'deformable'])
def test_ideal_imus_equal_finite_differences_of_the_sensor_frames_pose(foundation):
    """Specific force R^T (p'' - g) and body rate from R^T R' of the sensor frame's pose (body_poses only),
    by 5-point central differences, against the IMUs' values from the kinematics: 1e-6 relative."""
    model = load_model(foundation=foundation)
    imus = _ideal_imus(model)
    q, qd, qdd = _trajectory(model)
    g = np.array([0.0, 0.0, -model.params.gravity_m_s2])
    h = 1e-3
    for t in (0.1, 0.7, 1.9):
        rate, force = imus.ideal(q(t), qd(t), qdd(t))
        poses = [imus.sensor_pose(q(t + k * h)) for k in (-2, -1, 0, 1, 2)]
        rot = [p[0] for p in poses]
        pos = [p[1] for p in poses]
        acc = (-pos[4] + 16 * pos[3] - 30 * pos[2] + 16 * pos[1] - pos[0]) / (12 * h * h)
        rdot = (-rot[4] + 8 * rot[3] - 8 * rot[1] + rot[0]) / (12 * h)
        skew = np.einsum('jca,jcb->jab', rot[2], rdot)          # R^T R' = [w]x, in the sensor frame
        rate_fd = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
        force_fd = np.einsum('jba,jb->ja', rot[2], acc - g)
        for j in range(len(imus.mounts)):
            assert np.linalg.norm(force[j] - force_fd[j]) <= 1e-6 * np.linalg.norm(force_fd[j])
            assert np.linalg.norm(rate[j] - rate_fd[j]) <= 1e-6 * np.linalg.norm(rate_fd[j])


def test_an_imu_at_rest_measures_gravity_up():
    model = load_model()
    imus = _ideal_imus(model)
    q = model.state_from_joints()
    rate, force = imus.ideal(q, np.zeros(4), np.zeros(4))
    assert np.allclose(rate, 0.0)
    rot, _ = imus.sensor_pose(q)
    np.testing.assert_allclose(np.einsum('jab,jb->ja', rot, force), [[0, 0, model.params.gravity_m_s2]] * 4,
                               atol=1e-12)


def _allan(x, rate_hz, taus):
    allantools = pytest.importorskip('allantools')
    got_taus, adev, _, _ = allantools.oadev(x, rate=rate_hz, data_type='freq', taus=np.asarray(taus))
    assert np.allclose(got_taus, taus)
    return adev


@pytest.mark.parametrize('kind', ['gyro', 'accel'])
def test_the_allan_deviation_matches_the_noise_density_and_the_bias_instability(kind):
    """ADIS16470 figures, 6 h at 100 Hz at rest: the Allan deviation at 0.1 s is N / sqrt(tau) (white noise
    dominates), and at the Gauss-Markov bias's peak (1.89 T_c) its part, with the white noise's taken out in
    quadrature, is the bias instability; each within 10 %, averaged over the three axes."""
    errors = IMU_PRESETS['adis16470'][kind]
    rate = 100.0
    triad = TriadErrors(errors, rate, np.random.SeedSequence(7))
    n = int(6 * 3600 * rate)
    y = triad.apply(np.zeros((n, 3))) - triad.turn_on          # the constant turn-on bias is no noise
    t_peak = GM_PEAK_TAU * errors.bias_correlation_time_s
    n_white = errors.noise_density
    short, peak = [], []
    for axis in range(3):
        adev = _allan(y[:, axis], rate, [0.1, t_peak])
        short.append(adev[0])
        peak.append(np.sqrt(adev[1] ** 2 - n_white ** 2 / t_peak))
    density = np.mean(short) * np.sqrt(0.1)
    instability = np.mean(peak)
    print(f'{kind}: noise density {density:.4g} (configured {n_white:.4g}), bias instability {instability:.4g} '
          f'(configured {errors.bias_instability:.4g})')
    assert density == pytest.approx(n_white, rel=0.10)
    assert instability == pytest.approx(errors.bias_instability, rel=0.10)


def test_a_block_of_samples_equals_one_sample_at_a_time_and_the_seed_decides():
    errors = IMU_PRESETS['adis16470']['gyro']
    true = np.random.default_rng(0).standard_normal((50, 3))
    a = TriadErrors(errors, 100.0, np.random.SeedSequence(3)).apply(true)
    one = TriadErrors(errors, 100.0, np.random.SeedSequence(3))
    b = np.array([one.apply(x) for x in true])
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)     # the same draws; the products round apart
    c = TriadErrors(errors, 100.0, np.random.SeedSequence(4)).apply(true)
    assert not np.allclose(a, c)


def test_saturation_and_resolution():
    from excavator_dynamics.sensors.noise import AxisErrors
    triad = TriadErrors(AxisErrors(range=2.0, resolution=0.5), 100.0, np.random.SeedSequence(0))
    np.testing.assert_array_equal(triad.apply(np.array([3.0, -0.3, 0.8])), [2.0, -0.5, 1.0])


def test_gnss_positions_map_back_through_the_librarys_inverse_and_pymap3d_to_the_antennas():
    from pyproj.enums import TransformDirection
    pytest.importorskip('pyproj')
    pymap3d = pytest.importorskip('pymap3d')      # an independent implementation of the geodesy
    from excavator_dynamics.sensors.gnss import enu_to_geodetic
    model = load_model()
    cfg = parse_sensors({'gnss': {'noise': False, 'datum': {'odom_yaw_deg': 30.0}}}, model=model)
    suite = SensorSuite(cfg, model, physics_rate_hz=1000.0)
    gnss = suite.gnss
    d = cfg.gnss
    to_geodetic = enu_to_geodetic(d.latitude_deg, d.longitude_deg, d.altitude_m)
    q, _, _ = _trajectory(model)
    for t in (0.0, 1.0, 2.5):
        fixes = gnss.sample(0, q(t))
        enu = gnss.antenna_enu(q(t))
        for i, fix in enumerate(fixes[:2]):
            back = to_geodetic.transform(fix.longitude_deg, fix.latitude_deg, fix.altitude_m,
                                         direction=TransformDirection.INVERSE)
            assert np.linalg.norm(np.array(back) - enu[i]) < 1e-3
            e, n, u = pymap3d.geodetic2enu(fix.latitude_deg, fix.longitude_deg, fix.altitude_m, d.latitude_deg,
                                           d.longitude_deg, d.altitude_m)
            assert np.linalg.norm(np.array([e, n, u]) - enu[i]) < 1e-3
            assert fix.status == 2
    # 2 km from the datum, where the ellipsoid falls 0.3 m below the ENU plane: still pymap3d's to 1 mm
    far = np.array([1500.0, -1300.0, 25.0])
    lon, lat, alt = to_geodetic.transform(*far)
    assert np.linalg.norm(np.array(pymap3d.geodetic2enu(lat, lon, alt, d.latitude_deg, d.longitude_deg,
                                                        d.altitude_m)) - far) < 1e-3
    assert alt > d.altitude_m + far[2] + 0.2
    for t in (0.0, 1.0, 2.5):
        fixes = gnss.sample(0, q(t))
        # the heading: the platform's x axis in ENU (odom turned by 30 deg, then the slew)
        assert np.isclose(np.angle(np.exp(1j * (fixes[2].yaw_rad - np.radians(30.0) - q(t)[0]))), 0.0, atol=1e-9)
    # the antennas where the model puts them: the platform's pose and the link frame's offsets
    from excavator_dynamics.conventions import R_REP_PAPER
    pose = model.body_poses(q(0.0))[1]
    odom = R_REP_PAPER @ (pose.origin_m + pose.rotation @ (R_REP_PAPER.T @ d.antennas[0][1]))
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    np.testing.assert_allclose(gnss.antenna_enu(q(0.0))[0], [c * odom[0] - s * odom[1], s * odom[0] + c * odom[1],
                                                             odom[2]], atol=1e-12)


def test_the_fix_status_sets_the_noise_and_the_status():
    pytest.importorskip('pyproj')
    model = load_model()
    suite = SensorSuite(parse_sensors({}, model=model), model, physics_rate_hz=1000.0)
    q = model.state_from_joints()
    assert suite.gnss.sample(0, q)[0].variance_enu_m2[0] == pytest.approx(1e-4)
    suite.set_fix_status('float', 0)
    assert suite.gnss.sample(0, q)[0].variance_enu_m2[0] == pytest.approx(0.09)
    suite.set_fix_status('none', 0)
    fix = suite.gnss.sample(0, q)[0]
    assert fix.status == -1 and np.isnan(fix.latitude_deg)


def test_the_packaged_file_loads_and_bad_fields_are_named(tmp_path):
    model = load_model()
    cfg = load_sensors(model=model)
    assert cfg.imu.preset == 'adis16470' and len(cfg.imu.mounts) == 4 and cfg.gnss.rate_hz == 10.0
    for section, message in [
        ({'imu': {'rate_hz': -1}}, 'sensors.imu.rate_hz: must be > 0'),
        ({'imu': {'class': 'bmx'}}, 'sensors.imu.class: must be one of adis16470, ideal'),
        ({'imu': {'gyro': {'noise_densty': 1.0}}}, 'sensors.imu.gyro.noise_densty: unknown figure'),
        ({'gnss': {'datum': {'latitude_deg': 91}}}, 'sensors.gnss.datum.latitude_deg: must be <= 90'),
        ({'imu': {'mounts': {'boom': {'xyz_m': [1, 2]}}}}, 'sensors.imu.mounts.boom.xyz_m: must have shape (3,)'),
        ({'gnss': {'enabled': 'yes'}}, 'sensors.gnss.enabled: must be true or false'),
        ({'gnss': {'rtk': 1}}, 'sensors.gnss.rtk: unknown key'),
        ({'seed': -1}, 'sensors.seed: must be a whole number'),
    ]:
        with pytest.raises(ConfigError, match=message.replace('(', r'\(').replace(')', r'\)')):
            parse_sensors(section, model=model)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('sensors:\n  imu:\n    rate_hz: 300.0\n')
    with pytest.raises(ConfigError, match=r'bad.yaml: sensors.imu.rate_hz: physics_rate_hz / rate_hz'):
        SensorSuite(load_sensors(bad, model=model), model, physics_rate_hz=1000.0)


def test_the_schedule_rates_latency_and_determinism():
    pytest.importorskip('pyproj')
    from excavator_dynamics.sensors import SensorInputs
    model = load_model()
    cfg = parse_sensors({}, model=model)
    q, qd, qdd = _trajectory(model)

    def run():
        suite = SensorSuite(cfg, model, physics_rate_hz=1000.0)
        released = []
        for step in range(1001):
            t = step / 1000.0
            suite.record(step, SensorInputs(q(t), qd(t), qdd(t)))
            if step % 4 == 0:       # a publication every 4 steps
                released += [(step * 1_000_000, s) for group in suite.release(step * 1_000_000) for s in group]
        return released

    a, b = run(), run()
    stamps = {}
    for now, s in a:
        stamps.setdefault(s.key, []).append(s.stamp_ns)
        latency = 2_000_000 if s.key.startswith('imu') else 50_000_000
        assert s.stamp_ns + latency <= now < s.stamp_ns + latency + 4_000_000
    assert np.all(np.diff(stamps['imu_boom']) == 10_000_000) and np.all(np.diff(stamps['gnss_antenna1']) == 100_000_000)
    assert len(stamps['imu_boom']) == 100 and len(stamps['gnss_heading']) == 10
    assert [(n, s.key, s.stamp_ns) for n, s in a] == [(n, s.key, s.stamp_ns) for n, s in b]
    for (_, x), (_, y) in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            assert np.array_equal(u, v, equal_nan=True) if isinstance(u, np.ndarray) else u == v


def test_the_example_complementary_filter_tracks_the_joints_over_the_digging_cycle():
    """examples/imu_joint_angles.py (docs/sensors.md): within 0.3 deg RMS on the boom and the arm (the
    accelerometers' turn-on bias), 1 deg on the bucket (its own acceleration while it curls)."""
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        'imu_joint_angles', Path(__file__).resolve().parents[1] / 'examples' / 'imu_joint_angles.py')
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    _, est, true = example.estimate()
    rms = np.degrees(np.sqrt(np.mean((est - true) ** 2, axis=0)))
    assert np.all(rms < [0.3, 0.3, 1.0]), rms


def test_the_imu_arrays_one_call_is_its_triads_one_by_one_and_its_state_theirs():
    """The IMU array's compiled call (kinematics and errors of every IMU at once, draws in blocks) gives each
    triad's own errors of the same seed (TriadErrors.apply one sample at a time, within the products'
    rounding), its state mid-block is the triads' exactly, and a new array of the seed set to it continues
    bit for bit (a replay)."""
    import json
    model = load_model(foundation='deformable')
    cfg = parse_sensors({}, model=model).imu
    imus = ImuArray(cfg, model, np.random.SeedSequence(5))
    imus.bank.block = 100           # blocks of 100 samples' draws: the 250 below cross two
    seeds = np.random.SeedSequence(5).spawn(len(cfg.mounts))
    triads = [[TriadErrors(e, cfg.rate_hz, s, noise=cfg.noise) for e, s in zip((cfg.gyro, cfg.accel), ss.spawn(2),
                                                                               strict=True)] for ss in seeds]
    q, qd, qdd = _trajectory(model)
    copy = None
    for i, t in enumerate(np.arange(250) * 0.01):
        rate, force = imus.ideal(q(t), qd(t), qdd(t))
        want = [[g.apply(r), a.apply(f)] for (g, a), r, f in zip(triads, rate, force, strict=True)]
        samples = imus.sample(0, q(t), qd(t), qdd(t))
        got = [[s.angular_velocity_rad_s, s.linear_acceleration_m_s2] for s in samples]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        if copy is not None:
            other = copy.sample(0, q(t), qd(t), qdd(t))
            assert all(np.array_equal(a.linear_acceleration_m_s2, b.linear_acceleration_m_s2)
                       and np.array_equal(a.angular_velocity_rad_s, b.angular_velocity_rad_s)
                       for a, b in zip(samples, other, strict=True))
        if i == 137:
            state = imus.state()
            assert json.dumps(state) == json.dumps([[g.state(), a.state()] for g, a in triads])
            copy = ImuArray(cfg, model, np.random.SeedSequence(5))       # the constant errors: the seed's
            copy.set_state(json.loads(json.dumps(state)))


def test_normal_draws_in_blocks_are_one_call_a_sample_and_their_state_the_generators():
    """The GNSS's draws (NormalDraws, a block of samples a numpy call) are those of a standard_normal call a
    sample, its state mid-block is that generator's exactly, and draws set to it continue bit for bit."""
    import json

    from excavator_dynamics.sensors.noise import NormalDraws
    draws = NormalDraws(np.random.Generator(np.random.PCG64(7)), 6, block=100)
    one = np.random.Generator(np.random.PCG64(7))
    copy = None
    for i in range(250):                                    # more than two blocks
        row = draws.next()
        assert row == one.standard_normal(6).tolist()
        if copy is not None:
            assert copy.next() == row
        if i == 137:
            state = json.loads(json.dumps(draws.state()))
            assert state == one.bit_generator.state
            copy = NormalDraws(np.random.Generator(np.random.PCG64(0)), 6, block=100)
            copy.set_state(state)


@pytest.mark.parametrize('foundation', ['rigid', 'deformable'])
@pytest.mark.parametrize('soil', [True, False])
def test_the_simulators_record_is_the_state_and_the_models_accelerations(foundation, soil):
    """The sensors' record the simulator writes as it steps (in the soil's compiled steps, or between steps
    split there without soil) holds each recorded step's state and the model's forward dynamics at it
    (ExcavatorModel.actuator_accelerations under the held actuators and the tip force of the step before),
    bit for bit; the steps are the same bits as without the record; and the IMUs of a recorded row measure what
    they measure at that state and those accelerations."""
    from excavator_dynamics.conventions import record_offsets, record_width
    from excavator_dynamics.sim.simulator import Simulator
    from excavator_dynamics.soil import load_soil
    model = load_model(foundation=foundation)
    sims = [Simulator(model, rate_hz=1000.0, soil=load_soil(model) if soil else None) for _ in range(2)]
    n = model.dof
    at_q, at_qd, at_qdd = record_offsets(n)[:3]
    ring = np.full((8, record_width(n)), -1.0)
    cfg = parse_sensors({}, model=model).imu
    recorded, given = (ImuArray(cfg, model, np.random.SeedSequence(3)) for _ in range(2))
    for sim in sims:
        sim.command(slew_torque_nm=2.0e4, cylinder_forces_n=np.array([4.0e5, -1.5e5, 1.0e5]))
    step = 3                        # the sensors' count: three steps before the simulator's first
    for i in range(30):
        k = 7 + i % 5               # batches that end on, before and after the recorded steps
        sims[0].step(k, ring, 10, step)
        sims[1].step(k)
        step += k
        np.testing.assert_array_equal(sims[0].q, sims[1].q)
        np.testing.assert_array_equal(sims[0].qd, sims[1].qd)
        sim = sims[0]
        if step % 10 == 0:          # the batch ended on a recorded step: the state now
            row = ring[(step // 10) % 8]
            assert row[0] == step
            np.testing.assert_array_equal(row[at_q:at_q + n], sim.q)
            np.testing.assert_array_equal(row[at_qd:at_qd + n], sim.qd)
            a = sim._actuators
            qdd = sim.data.loaded.actuator_accelerations(sim.q, sim.qd, float(a[0]), a[1:], sim._tip_force)
            np.testing.assert_array_equal(row[at_qdd:at_qdd + n], qdd)
            assert np.abs(qdd).max() > 1e-3
        last = step // 10 * 10
        if last > 3:
            row = ring[(last // 10) % 8]
            assert row[0] == last
            a = recorded.take(0, ring, 10, last)
            b = given.sample(0, row[at_q:at_q + n], row[at_qd:at_qd + n], row[at_qdd:at_qdd + n])
            np.testing.assert_array_equal(a.values, b.values)
    assert ring[:, 0].min() > 0


def test_the_sensor_encoder_gives_rosbags_bytes_of_every_kind_of_sample():
    """SensorEncoder's patched templates are rosbags' serialization of sensor_message: IMUs, fixes with and
    without a fix, the heading, the transducers' JointState and FluidPressure; released together or alone; an
    IMU array's sample times on the simulator's path, which write their messages' bytes themselves once the
    encoder has taught the array their layout (the node's path), over more than a chunk of them."""
    pytest.importorskip('pyproj')
    from excavator_dynamics.recording.cdr import SensorEncoder
    from excavator_dynamics.recording.messages import typestore
    from excavator_dynamics.sensors.transducers import HydraulicTransducers
    model = load_model()
    cfg = parse_sensors({'hydraulic': {'strokes': {'enabled': True}}}, model=model)
    suite = SensorSuite(cfg, model, physics_rate_hz=1000.0)
    transducers = HydraulicTransducers(cfg.hydraulic, np.random.SeedSequence(1))
    encoder = SensorEncoder(typestore())
    q, qd, qdd = _trajectory(model)
    n = 0
    for i, t in enumerate(np.arange(80) * 0.01):
        if i == 25:
            suite.set_fix_status('none', 0)
        stamp = 1_000_000_000 * 7 + i * 10_000_000
        imus = suite.imus.sample(stamp, q(t), qd(t), qdd(t))
        assert (imus.messages is None) == (i == 0)
        for s, (key, data) in zip(imus, encoder.encode(imus), strict=True):
            assert key == s.key and data == encoder.serialize(s), (key, s)
            n += 1
        if imus.messages is not None:        # the bytes the IMUs' compiled call wrote (what the node publishes)
            assert [bytes(v) for v in imus.messages] == [encoder.serialize(s) for s in imus]
        samples = list(imus)                # the samples one by one: the encoder's templates
        fixes = suite.gnss.sample(stamp, q(t))      # GnssSamples with a fix, a list without
        for s, (key, data) in zip(fixes, encoder.encode(fixes), strict=True):
            assert key == s.key and data == encoder.serialize(s), (key, s)
        if getattr(fixes, 'messages', None) is not None:    # the bytes the receiver wrote (the node publishes)
            assert [bytes(v) for v in fixes.messages] == [encoder.serialize(s) for s in fixes]
            n += 1
        if i % 3 == 0:
            samples += fixes
        samples += transducers.sample(stamp, np.full((4, 2), 1.0e7 + i), 2.0e7, np.array([2.5, 2.1, 1.7]))
        blocks = [samples] if i % 2 else [[s] for s in samples]
        for block in blocks:
            for s, (key, data) in zip(block, encoder.encode(block), strict=True):
                assert key == s.key and data == encoder.serialize(s), (key, s)
                n += 1
    assert n > 900 + 20 and all(v is not None for v in encoder._templates.values())


def test_a_state_that_is_not_finite_gives_no_samples():
    """A divergence (a NaN or an infinity in q or qd, even where the other is zero) recorded gives no sample of
    any group at its step, counted; nor does a step not recorded (a reset's); no error advances: the next
    samples are those of a suite that never saw them."""
    pytest.importorskip('pyproj')
    from excavator_dynamics.sensors import SensorInputs
    model = load_model()
    q, qd, qdd = _trajectory(model)

    def numbers(released):
        return np.hstack([np.ravel(v) for group in released for s in group for v in s
                          if isinstance(v, (float, np.ndarray))])
    cfg = parse_sensors({'imu': {'rate_hz': 10.0}}, model=model)        # both groups every 100 steps
    suite, clean = (SensorSuite(cfg, model, physics_rate_hz=1000.0) for _ in range(2))
    a, b = [], []

    def record(s, out, step, x):
        s.record(step, x)
        out += s.release(s.stamp_ns(step) + 60_000_000)
    for s, out in ((suite, a), (clean, b)):
        s.attach(0, 4)
        record(s, out, 100, SensorInputs(q(0.5), qd(0.5), qdd(0.5)))
    for k, (bad, which) in enumerate([(b, w) for b in (np.nan, np.inf, -np.inf) for w in ('q', 'qd')]):
        state = {'q': q(0.5), 'qd': np.zeros(model.dof)}
        state[which][1] = bad
        record(suite, a, 200 + 100 * k, SensorInputs(state['q'], state['qd'], qdd(0.5)))
    later = SensorInputs(q(0.7), qd(0.7), qdd(0.7))
    record(suite, a, 900, later)         # step 800 not recorded
    record(clean, b, 200, later)
    assert suite.dropped_count == 2 * 7 and clean.dropped_count == 0
    assert len(a) == len(b) == 4 and sum(map(len, a)) == 2 * 4 + 2 * 3
    np.testing.assert_array_equal(numbers(a), numbers(b))


def test_the_sensor_bench_tells_the_batches_that_sample_or_release():
    """excavator bench --node --sensors times batches by their place in the schedule: at the defaults (IMUs
    every 10 steps, released 2 ms later; GNSS every 100, 50 ms later; batches of 4 steps) the batches that
    neither sample nor release are the ten the node's physics thread showed as such (25 Dec probe)."""
    pytest.importorskip('pyproj')
    from excavator_dynamics.bench.sensors import _busy_classes
    model = load_model(foundation='deformable')
    suite = SensorSuite(parse_sensors({}, model=model), model, physics_rate_hz=1000.0)
    cycle, busy = _busy_classes(suite, 4, 1_000_000)
    assert cycle == 100
    assert set(range(0, 100, 4)) - busy == {4, 12, 24, 32, 44, 52, 64, 72, 84, 92}


def test_the_sensor_bench_counts_what_the_busy_batches_cost_beyond_the_clean_ones():
    """The batch measure's arithmetic on batches of known cost: at 1 kHz with a schedule of 100 steps, two
    busy places costing 50 and 150 µs beyond clean batches of 300 µs are 2 ms of CPU a second, which is
    2 / (22 - 2) = 10 % of a node at 0.022 cores."""
    from excavator_dynamics.bench.sensors import _batch_fraction
    batches = [(c, 300_000 + d) for c in (4, 12, 24) for d in (-1_000, 1_000)]     # clean: 300 µs on average
    batches += [(0, 340_000), (0, 360_000), (8, 450_000)]
    clean, cpu_s, fraction = _batch_fraction(batches, {0, 8}, 100, 1000.0, 0.022)
    assert clean == pytest.approx(300e-6, rel=1e-12)
    assert cpu_s == pytest.approx(2e-3, rel=1e-12)
    assert fraction == pytest.approx(0.1, rel=1e-12)


def test_the_imus_compiled_call_hands_each_message_to_its_sink_at_release_and_never_ahead():
    """With sinks (``ImuArray.publish_through``: what the node gives it, rcl's publish and its publishers),
    each IMU's message bytes go to its sink, with its context, from the compiled call that measures a sample
    time at its release: the bytes the recording keeps, in the form rcl_publish_serialized_message takes
    (an rcutils_uint8_array_t: address, length, capacity). A sample time computed ahead (a flush) is not
    sent then: the node publishes it at its release. A sink's error raises, naming its topic."""
    import ctypes

    from excavator_dynamics.recording.cdr import SensorEncoder
    from excavator_dynamics.recording.messages import typestore
    from excavator_dynamics.sensors import SensorInputs
    model = load_model()
    suite = SensorSuite(parse_sensors({'gnss': {'enabled': False}}, model=model), model, physics_rate_hz=1000.0)
    imus, encoder = suite.imus, SensorEncoder(typestore())
    sent: list[tuple[int, bytes, int, int]] = []

    @ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_uint64, ctypes.c_uint64, ctypes.c_uint64)
    def sink(context, message, allocation):
        buffer, length, capacity = (ctypes.c_uint64 * 3).from_address(message)
        sent.append((context, ctypes.string_at(buffer, length), capacity, allocation))
        return 7 if context == 99 else 0
    contexts = [1000 + i for i in range(len(imus.mounts))]
    imus.publish_through(ctypes.cast(sink, ctypes.c_void_p).value, contexts)
    q, qd, qdd = _trajectory(model)
    suite.attach(0, 4)
    released = []
    for step in range(1, 61):
        t = step / 1000.0
        suite.record(step, SensorInputs(q(t), qd(t), qdd(t)))
        if step == 31:
            suite.flush(step)           # the sample time of step 30, computed ahead of its release at 32
            assert len(sent) == 4           # the sample time of step 20 alone, released at 24
        if step % 4 == 0:
            for samples in suite.release(suite.stamp_ns(step)):
                if not samples.published:
                    encoder.encode(samples)     # what the node's publication does: the first teaches the layout
                released.append(samples)
    # steps 10 .. 50, released at 12, 24, 32, 44, 52: the first teaches the layout, the third was computed ahead
    assert [s.published for s in released] == [False, True, False, True, True]
    assert len(sent) == 4 * 3
    byte_strings = [bytes(v) for s in released if s.published for v in s.messages]
    assert [data for _, data, _, _ in sent] == byte_strings
    assert byte_strings == [encoder.serialize(x) for s in released if s.published for x in s]
    assert [c for c, _, _, _ in sent] == contexts * 3
    assert all(capacity == len(data) and allocation == 0 for _, data, capacity, allocation in sent)
    imus.publish_through(ctypes.cast(sink, ctypes.c_void_p).value, [1000, 99, 1002, 1003])
    suite.record(70, SensorInputs(q(0.07), qd(0.07), qdd(0.07)))
    with pytest.raises(RuntimeError, match='sink of imu_boom returned an error'):
        suite.release(suite.stamp_ns(72))
    imus.publish_through(None)
    assert imus.sample(0, q(0.1), qd(0.1), qdd(0.1)).published is False
