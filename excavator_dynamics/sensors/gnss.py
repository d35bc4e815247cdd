"""GNSS on the cab: the two antennas' positions as latitude, longitude and height (WGS84) from a local datum
through PROJ (pyproj: the datum's topocentric frame, then geocentric to geodetic, on WGS84), RTK-class noise by
fix status, and the dual-antenna heading. No ROS import.

The datum is odom's origin (the paper's O); odom's x axis points ``odom_yaw_deg`` counter-clockwise from
east, z up: ENU = Rz(odom_yaw) odom. The heading is the platform's x axis's yaw in ENU (counter-clockwise
from east, REP 103), from the horizontal baseline antenna1 -> antenna2 less that baseline's own yaw in the
platform frame; with noise it comes from the noisy antenna positions, so the two are consistent.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..conventions import R_REP_PAPER, given_record
from .config import GnssConfig
from .kernel import antenna_enu
from .messages import MessageLayout, MessagePacker, SampleTime
from .noise import NormalDraws

#: sensor_msgs/NavSatStatus values, by fix status (fix and float are both carrier-phase: GBAS; none: no fix)
STATUS_CODE = {'fix': 2, 'float': 2, 'none': -1}


class FixSample(NamedTuple):
    key: str
    stamp_ns: int
    frame_id: str
    status: int                     # NavSatStatus: 2 GBAS (RTK fix or float), -1 no fix
    latitude_deg: float             # NaN without a fix
    longitude_deg: float
    altitude_m: float               # above the WGS84 ellipsoid
    variance_enu_m2: np.ndarray     # (3,) east, north, up (the diagonal of position_covariance); NaN: unknown


class HeadingSample(NamedTuple):
    key: str
    stamp_ns: int
    frame_id: str
    yaw_rad: float                  # the platform's x axis, counter-clockwise from east (none without a fix)
    variance_rad2: float


def enu_to_geodetic(latitude_deg: float, longitude_deg: float, altitude_m: float) -> Any:
    """A pyproj Transformer from a datum's local ENU (m) to WGS84 (longitude deg, latitude deg, height m):
    PROJ's ``topocentric`` conversion inverted, then ``cart`` inverted (geocentric to geodetic), in one
    pipeline. pyproj's Transformer is thread-safe (3.1+)."""
    try:
        from pyproj import Transformer
    except ImportError as exc:      # an optional dependency: the sensors extra
        raise ImportError('GNSS sensors need pyproj: pip install "excavator_dynamics[sensors]" '
                          '(or turn them off: sensors.gnss.enabled: false)') from exc
    return Transformer.from_pipeline(
        f'+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 +lat_0={latitude_deg!r} '
        f'+lon_0={longitude_deg!r} +h_0={altitude_m!r} +step +inv +proj=cart +ellps=WGS84')


class GnssSamples(SampleTime):
    """One sample time of a :class:`GnssReceiver` with a fix (fix or float): both antennas' :class:`FixSample`
    and the :class:`HeadingSample`, made when read from ``numbers`` (each antenna's latitude, longitude and
    height, then the heading's sin and cos of half the yaw: their messages' order); once the receiver knows
    the messages of the fix status (:meth:`GnssReceiver.write_messages`), ``messages``: their bytes (a
    :class:`~.messages.SampleTime`)."""

    __slots__ = ('numbers', 'receiver', 'status', 'yaw_rad')

    def __init__(self, receiver: GnssReceiver, stamp_ns: int, status: str, numbers: list[float], yaw_rad: float,
                 messages: tuple[bytes, ...] | None = None) -> None:
        super().__init__(receiver.sample_keys, stamp_ns, messages)
        self.receiver, self.status, self.numbers, self.yaw_rad = receiver, status, numbers, yaw_rad

    def _sample(self, i: int) -> Any:
        r = self.receiver
        if i == len(self.keys) - 1:
            h = r.config.sigma_m[self.status][0]
            return HeadingSample('gnss_heading', self.stamp_ns, r.frames[0], self.yaw_rad,
                                 2.0 * h * h / r.baseline_m ** 2)
        lat, lon, alt = self.numbers[3 * i:3 * i + 3]
        return FixSample(r.keys[i], self.stamp_ns, r.frames[i], STATUS_CODE[self.status], lat, lon, alt,
                         r.variance[self.status])


class GnssReceiver:
    """The dual-antenna receiver of a :class:`GnssConfig` on the model's platform."""

    def __init__(self, config: GnssConfig, model, seed: np.random.SeedSequence, *, fix_status: str = 'fix') -> None:
        self.config, self.model = config, model
        self._to_geodetic = enu_to_geodetic(config.latitude_deg, config.longitude_deg, config.altitude_m).transform
        self.points = np.array([R_REP_PAPER.T @ xyz for _, xyz in config.antennas])   # platform body frame
        self.keys = tuple(f'gnss_{name}' for name, _ in config.antennas)
        self.sample_keys = (*self.keys, 'gnss_heading')        # a sample time's with a fix
        self.frames = tuple(f'gnss_{name}' for name, _ in config.antennas)
        yaw = math.radians(config.odom_yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        self.enu_from_paper = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_REP_PAPER
        base = np.asarray(config.antennas[1][1] - config.antennas[0][1], dtype=float)
        self.baseline_yaw = math.atan2(base[1], base[0])            # in the platform link frame
        self.baseline_m = float(np.hypot(base[0], base[1]))
        (rng,) = [np.random.Generator(np.random.PCG64(s)) for s in seed.spawn(1)]
        self._draws = NormalDraws(rng, 6)      # both antennas' east, north, up
        self._p = model.bound_parameters       # its kinematics (no payload changes them)
        self._enu = np.empty((len(self.points), 3))
        self.fix_status = fix_status
        #: the fixes' ENU variance diagonal by fix status (read-only: every fix of a status shares it)
        self.variance = {status: np.array([h, h, v]) ** 2 for status, (h, v) in config.sigma_m.items()}
        for variance in self.variance.values():
            variance.setflags(write=False)
        #: by fix status, its sample times' messages made from their numbers (:meth:`write_messages`)
        self._packers: dict[str, MessagePacker] = {}

    def write_messages(self, status: str, layout: MessageLayout) -> None:
        """From now on, make each sample time of fix status ``status`` (fix or float) its messages' bytes as well
        (:attr:`GnssSamples.messages`: the layout's template with :attr:`GnssSamples.numbers` at its slots)."""
        self._packers[status] = MessagePacker(layout)

    def set_fix_status(self, status: str) -> None:
        if status not in STATUS_CODE:
            raise ValueError(f'gnss fix status must be one of {", ".join(STATUS_CODE)}, got {status!r}')
        self.fix_status = status

    def _enu_at(self, ring: np.ndarray, period: int, step: int) -> np.ndarray | None:
        if not antenna_enu(ring, period, step, self._p, self.points, self.enu_from_paper, self._enu):
            return None
        return self._enu

    def antenna_enu(self, q: np.ndarray, qd: np.ndarray | None = None) -> np.ndarray | None:
        """(2, 3) the antennas' phase centres in the datum's ENU (m) at q, in one compiled call
        (:func:`.kernel.antenna_enu`); None if the state is not finite. The receiver's own array: read it at once."""
        return self._enu_at(given_record(q, qd), 1, 0)

    def sample(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray | None = None) -> Sequence[Any] | None:
        """The fixes of both antennas and the heading at the given state (:meth:`take`)."""
        return self.take(stamp_ns, given_record(q, qd), 1, 0)

    def take(self, stamp_ns: int, ring: np.ndarray, period: int, step: int) -> Sequence[Any] | None:
        """The fixes of both antennas and the heading (:class:`GnssSamples`; without a fix, a list of the
        fixes alone) at the recorded physics step ``step`` (None, with no draw taken, if the row holds another
        step or its state is not finite)."""
        enu = self._enu_at(ring, period, step)
        if enu is None:
            return None
        status = self.fix_status
        d = self.config
        if status == 'none':
            nan = float('nan')
            return [FixSample(k, stamp_ns, f, STATUS_CODE[status], nan, nan, nan, np.full(3, nan))
                    for k, f in zip(self.keys, self.frames, strict=True)]     # no fix: no heading either
        h, v = d.sigma_m[status]
        # in floats: each numpy call costs tens of µs after the physics thread's sleep (docs/performance.md)
        draws = self._draws.next() if d.noise else [0.0] * 6
        to_geodetic = self._to_geodetic
        (e1, n1, u1), (e2, n2, u2) = enu.tolist()
        e1, n1, u1 = e1 + draws[0] * h, n1 + draws[1] * h, u1 + draws[2] * v
        e2, n2, u2 = e2 + draws[3] * h, n2 + draws[4] * h, u2 + draws[5] * v
        lon1, lat1, alt1 = to_geodetic(e1, n1, u1)      # scalars: a third of the cost of one call on arrays
        lon2, lat2, alt2 = to_geodetic(e2, n2, u2)
        yaw = math.atan2(n2 - n1, e2 - e1) - self.baseline_yaw
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        numbers = [lat1, lon1, alt1, lat2, lon2, alt2, math.sin(0.5 * yaw), math.cos(0.5 * yaw)]
        packer = self._packers.get(status)
        return GnssSamples(self, stamp_ns, status, numbers, yaw,
                           None if packer is None else packer.pack(numbers, stamp_ns))

    def state(self) -> dict:
        return {'rng': self._draws.state(), 'fix_status': self.fix_status}

    def set_state(self, state: dict) -> None:
        self._draws.set_state(state['rng'])
        self.fix_status = state['fix_status']
