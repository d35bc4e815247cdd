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
from typing import Any, NamedTuple

import numpy as np

from ..conventions import R_REP_PAPER, record_offsets, record_width
from .config import GnssConfig
from .kernel import antenna_enu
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


class GnssReceiver:
    """The dual-antenna receiver of a :class:`GnssConfig` on the model's platform."""

    def __init__(self, config: GnssConfig, model, seed: np.random.SeedSequence, *, fix_status: str = 'fix') -> None:
        self.config, self.model = config, model
        self._to_geodetic = enu_to_geodetic(config.latitude_deg, config.longitude_deg, config.altitude_m).transform
        self.points = np.array([R_REP_PAPER.T @ xyz for _, xyz in config.antennas])   # platform body frame
        self.keys = tuple(f'gnss_{name}' for name, _ in config.antennas)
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
        self._given = np.zeros((1, record_width(model.dof)))     # a record of one given state (sample())
        self._enu = np.empty((len(self.points), 3))
        self.fix_status = fix_status
        #: the fixes' ENU variance diagonal by fix status (read-only: every fix of a status shares it)
        self._variance = {status: np.array([h, h, v]) ** 2 for status, (h, v) in config.sigma_m.items()}
        for variance in self._variance.values():
            variance.setflags(write=False)

    def set_fix_status(self, status: str) -> None:
        if status not in STATUS_CODE:
            raise ValueError(f'gnss fix status must be one of {", ".join(STATUS_CODE)}, got {status!r}')
        self.fix_status = status

    def _given_state(self, q: np.ndarray, qd: np.ndarray | None) -> np.ndarray:
        """A record (step 0, period 1) of the given state (qd only checked: zeros if None)."""
        n = self.model.dof
        at_q, at_qd = record_offsets(n)[:2]
        rec = self._given
        rec[0, at_q:at_q + n] = q
        rec[0, at_qd:at_qd + n] = 0.0 if qd is None else qd
        return rec

    def _enu_at(self, ring: np.ndarray, period: int, step: int) -> np.ndarray | None:
        if not antenna_enu(ring, period, step, self._p, self.points, self.enu_from_paper, self._enu):
            return None
        return self._enu

    def antenna_enu(self, q: np.ndarray, qd: np.ndarray | None = None) -> np.ndarray | None:
        """(2, 3) the antennas' phase centres in the datum's ENU (m) at q, in one compiled call
        (:func:`.kernel.antenna_enu`); None if the state is not finite. The receiver's own array: read it at once."""
        return self._enu_at(self._given_state(q, qd), 1, 0)

    def sample(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray | None = None) -> list | None:
        """The fixes of both antennas and the heading at the given state (:meth:`take`)."""
        return self.take(stamp_ns, self._given_state(q, qd), 1, 0)

    def take(self, stamp_ns: int, ring: np.ndarray, period: int, step: int) -> list | None:
        """The fixes of both antennas and the heading at the recorded physics step ``step`` (None, with no draw
        taken, if the row holds another step or its state is not finite)."""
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
        to_geodetic, variance, code = self._to_geodetic, self._variance[status], STATUS_CODE[status]
        measured = [(e + draws[3 * i] * h, n + draws[3 * i + 1] * h, u + draws[3 * i + 2] * v)
                    for i, (e, n, u) in enumerate(enu.tolist())]
        out: list = []
        for k, f, (e, n, u) in zip(self.keys, self.frames, measured, strict=True):
            lon, lat, alt = to_geodetic(e, n, u)        # scalars: a third of the cost of one call on arrays
            out.append(FixSample(k, stamp_ns, f, code, lat, lon, alt, variance))
        yaw = math.atan2(measured[1][1] - measured[0][1], measured[1][0] - measured[0][0]) - self.baseline_yaw
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        out.append(HeadingSample('gnss_heading', stamp_ns, self.frames[0], yaw, 2.0 * h * h / self.baseline_m ** 2))
        return out

    def state(self) -> dict:
        return {'rng': self._draws.state(), 'fix_status': self.fix_status}

    def set_state(self, state: dict) -> None:
        self._draws.set_state(state['rng'])
        self.fix_status = state['fix_status']
