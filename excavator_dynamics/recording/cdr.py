"""CDR encoding: where each number of a message sits in its bytes, and snapshots to CDR at speed.

:class:`CdrLayout` learns, from rosbags' own serialization (``typestore.serialize_cdr``) of a copy with
sentinel values, the byte offset of every float64 and (u)int32 of one message shape; it decodes many
messages at once with numpy (the bag tools) and patches numbers into a template (the recorder).
:class:`SnapshotEncoder` turns a Snapshot into the CDR bytes of every topic the node publishes and ``/tf``:
rosbags serializes the first snapshot's messages, later ones only patch their numbers in, scattered from the
Simulator's outputs array (:data:`~excavator_dynamics.sim.simulator.SNAPSHOT_NUMBERS`) with one index map.
"""
from __future__ import annotations

import copy
import math
import operator
import struct
import sys
import weakref
from collections.abc import Callable, Iterator, Mapping, Sequence
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from rosbags.interfaces import Nodetype

from excavator_dynamics.recording.messages import NS_PER_S, MessageFactory, TfChain
from excavator_dynamics.sim.simulator import SNAPSHOT_NUMBERS

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['CdrLayout', 'SensorEncoder', 'SnapshotEncoder', 'numeric_leaves']

_KINDS = {'float64': 'f8', 'int32': 'i4', 'uint32': 'u4'}


def numeric_leaves(ts: Typestore, msgtype: str, msg: Any, prefix: str = '') -> Iterator[tuple[str, str, Any, Any]]:
    """Yield ``(path, kind, container, key)`` for every float64 ('f8') and (u)int32 ('u4'/'i4') leaf."""
    for name, (nodetype, desc) in ts.fielddefs[msgtype][1]:
        attr = name if hasattr(msg, name) else f'{name}_'
        value = getattr(msg, attr)
        path = f'{prefix}{name}'
        if nodetype == Nodetype.BASE:
            kind = _KINDS.get(desc[0])
            if kind is not None:
                yield path, kind, msg, attr
        elif nodetype == Nodetype.NAME:
            yield from numeric_leaves(ts, desc, value, f'{path}.')
        else:
            (sub_type, sub_desc), _ = desc
            if sub_type == Nodetype.BASE:
                if sub_desc[0] == 'float64':
                    for i in range(len(value)):
                        yield f'{path}.{i}', 'f8', value, i
            elif sub_type == Nodetype.NAME:
                for i, item in enumerate(value):
                    yield from numeric_leaves(ts, sub_desc, item, f'{path}.{i}.')



class CdrLayout:
    """Where each number of one message shape sits in its little-endian CDR bytes.

    Learned from rosbags (``typestore.serialize_cdr``) by serializing a copy of ``msg`` whose numbers are
    replaced by unique sentinels; valid for every message of the same type whose strings and sequences have
    the same lengths (hence the same byte length). Used to decode many messages at once with numpy
    (:meth:`decode`) and to patch numbers into a template (:meth:`patch`).

    Raises:
        ValueError: a sentinel was not found exactly once at an aligned offset (use per-message decoding).
    """

    def __init__(self, ts: Typestore, msgtype: str, msg: Any) -> None:
        probe = copy.deepcopy(msg)
        leaves = list(numeric_leaves(ts, msgtype, probe))
        if len({(id(c), k) for _, _, c, k in leaves}) != len(leaves):
            raise ValueError(f'{msgtype}: the message shares sub-messages')
        rng = np.random.default_rng(0x5EED)
        sentinels: list[float | int] = []
        for k, (_, kind, container, key) in enumerate(leaves):
            value: float | int = (float(rng.uniform(1.0e5, 2.0e5)) if kind == 'f8'
                                  else 0x3C000000 + 0x10001 * (k + 1))
            sentinels.append(value)
            if isinstance(key, str):
                setattr(container, key, value)
            else:
                container[key] = value
        data = bytes(ts.serialize_cdr(probe, msgtype))
        self.msgtype = msgtype
        self.length = len(data)
        self.template = bytes(ts.serialize_cdr(msg, msgtype))
        if len(self.template) != self.length:
            raise ValueError(f'{msgtype}: layout depends on the values')
        f8_paths, f8_idx, int_paths, int_idx, int_kinds = [], [], [], [], []
        for (path, kind, _, _), value in zip(leaves, sentinels, strict=True):
            pattern = struct.pack('<d', value) if kind == 'f8' else struct.pack('<I', value)
            pos = data.find(pattern)
            size = 8 if kind == 'f8' else 4
            if pos < 4 or data.find(pattern, pos + 1) != -1 or (pos - 4) % size:
                raise ValueError(f'{msgtype}: cannot locate {path}')
            if kind == 'f8':
                f8_paths.append(path)
                f8_idx.append((pos - 4) // 8)
            else:
                int_paths.append(path)
                int_idx.append((pos - 4) // 4)
                int_kinds.append(kind)
        self.f8_paths, self.int_paths, self.int_kinds = f8_paths, int_paths, int_kinds
        self.f8_index = np.array(f8_idx, dtype=np.int64)
        self.int_index = np.array(int_idx, dtype=np.int64)
        self.leaf_values = {p: v for (p, _, _, _), v in zip(leaves, sentinels, strict=True)}

    def decode(self, datas: Sequence[bytes | memoryview]) -> dict[str, np.ndarray]:
        """Return ``{path: column}`` (float64, int32 or uint32) for messages all of this layout's length."""
        n = len(datas)
        raw = np.frombuffer(b''.join(datas), dtype=np.uint8).reshape(n, self.length)
        out: dict[str, np.ndarray] = {}
        if len(self.f8_index):
            cols = (4 + 8 * self.f8_index[:, None] + np.arange(8)).ravel()
            f8 = np.ascontiguousarray(raw[:, cols]).view('<f8')
            out.update({p: f8[:, i] for i, p in enumerate(self.f8_paths)})
        if len(self.int_index):
            cols = (4 + 4 * self.int_index[:, None] + np.arange(4)).ravel()
            u4 = np.ascontiguousarray(raw[:, cols]).view('<u4')
            for i, (p, kind) in enumerate(zip(self.int_paths, self.int_kinds, strict=True)):
                out[p] = u4[:, i].view('<i4') if kind == 'i4' else u4[:, i]
        return out

    def patch(self, f8_dst: np.ndarray, f8_values: np.ndarray, int_dst: np.ndarray,
              int_values: np.ndarray) -> bytes:
        """Return the template with ``f8_values`` at f8 slots ``f8_dst`` and ``int_values`` at int slots."""
        buf = bytearray(self.template)
        if len(f8_dst):
            np.frombuffer(buf, dtype='<f8', count=(self.length - 4) // 8, offset=4)[f8_dst] = f8_values
        if len(int_dst):
            np.frombuffer(buf, dtype='<u4', count=(self.length - 4) // 4, offset=4)[int_dst] = int_values
        return bytes(buf)


class SnapshotEncoder:
    """Snapshot -> CDR bytes per topic, fast: rosbags serializes the first snapshot's messages; later ones
    patch their numbers into those bytes at the offsets a :class:`CdrLayout` found.

    Every topic's patched bytes are checked against rosbags' own serialization of the first snapshot; a
    topic that does not match (or whose layout cannot be learned) is serialized by rosbags every time.
    A snapshot's value vector is its :data:`SNAPSHOT_NUMBERS`: a Simulator's snapshot's outputs array itself
    (no copy), another snapshot's fields gathered. :meth:`encode` patches one buffer of its own in place:
    one encoder per thread.
    """

    def __init__(self, ts: Typestore, factory: MessageFactory, chain: TfChain | None) -> None:
        self.ts, self.factory, self.chain = ts, factory, chain
        self.fast: dict[str, tuple[CdrLayout, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.learned = False
        # SNAPSHOT_NUMBERS ends with its two scalars, cutting_depth_m and payload_mass_kg (see _parts)
        self._fields = operator.attrgetter(*(f for f, _ in SNAPSHOT_NUMBERS))
        self._width = sum(n for _, n in SNAPSHOT_NUMBERS)
        self._keys = list(factory.SNAPSHOT_KEYS) + (['tf'] if chain is not None else [])
        start = dict(zip((f for f, _ in SNAPSHOT_NUMBERS),
                         np.cumsum([0] + [n for _, n in SNAPSHOT_NUMBERS]).tolist(), strict=False))
        self._tf_inputs = [slice(start[f], start[f] + n) for f, n in
                           (('joint_positions_rad', 4), ('base_position_m', 3), ('base_orientation_xyzw', 4))]
        # all fast topics' templates in one buffer, each placed so that its CDR body is 8-byte aligned
        self._big = b''
        self.spans: list[tuple[str, int, int]] = []
        """``(topic key, start, length)`` of each fast topic's CDR in a row of :meth:`encode_many`."""
        self._f8_dst = self._f8_src = self._sec_dst = self._nsec_dst = np.zeros(0, dtype=np.int64)
        self._buf = bytearray()       # encode's buffer (the templates, patched in place) and its views
        self._buf_f8 = self._buf_u4 = np.zeros(0)
        self._view = memoryview(self._buf)
        self.last_vector: tuple[Any, np.ndarray] | None = None
        """The last snapshot :meth:`encode` took and its value vector (without /tf): a recorder of the
        snapshots a node publishes takes them from here instead of gathering them again."""

    @property
    def complete(self) -> bool:
        """True once every topic is encoded by patching (:attr:`spans` covers them all, in order)."""
        return self.learned and len(self.fast) == len(self._keys)

    def _parts(self, snap: Any) -> tuple[Any, ...]:
        """The :data:`SNAPSHOT_NUMBERS` fields of a snapshot, the two scalars last as one pair."""
        values = self._fields(snap)
        return (*values[:-2], values[-2:])

    def _numbers(self, snap: Any) -> np.ndarray:
        """The :data:`SNAPSHOT_NUMBERS` of a snapshot: a Simulator's outputs array (the ``.base`` of its
        first and last array fields), else its fields gathered."""
        base = getattr(snap.joint_positions_rad, 'base', None)
        if base is not None and base.shape == (self._width,) and snap.tip_force_bucket_n.base is base:
            return base
        return np.concatenate(self._parts(snap), dtype=float)

    def vectors(self, snaps: Sequence[Any], numbers: Sequence[np.ndarray | None] | None = None) -> np.ndarray:
        """(n, ·) value vectors of ``snaps``: the :data:`SNAPSHOT_NUMBERS`, then (with a chain) the
        rows of ``/tf`` (:meth:`TfChain.values`), flattened. ``numbers``: the first part of each, if known
        already (another encoder's :attr:`last_vector` of the same snapshot; None where not)."""
        if numbers is not None and all(v is not None for v in numbers):
            vecs = np.array(numbers, dtype=float)
        else:
            vecs = np.concatenate([self._numbers(snap) for snap in snaps], dtype=float)
        if vecs.size != len(snaps) * self._width:
            raise ValueError(f'snapshots of {vecs.size / len(snaps):g} numbers, expected {self._width}')
        vecs = vecs.reshape(len(snaps), -1)
        if self.chain is None:
            return vecs
        tf = self.chain.values(*(vecs[:, sl] for sl in self._tf_inputs))
        return np.concatenate([vecs, tf.reshape(len(vecs), -1)], axis=1)

    def vector(self, snap: Any) -> np.ndarray:
        """The value vector of one snapshot (:meth:`vectors`)."""
        return self._numbers(snap) if self.chain is None else self.vectors([snap])[0]

    def messages(self, snap: Any, t_ns: int, vec: np.ndarray) -> dict[str, Any]:
        msgs = self.factory.snapshot(snap, t_ns)
        if self.chain is not None:
            msgs['tf'] = self.factory.tf(t_ns, self.chain, vec[-7 * len(self.chain.children):].reshape(-1, 7))
        return msgs

    def _learn(self, snap: Any, t_ns: int, vec: np.ndarray, msgtypes: Mapping[str, str]) -> None:
        self.learned = True
        sizes = [n for _, n in SNAPSHOT_NUMBERS]
        if len(np.concatenate([np.ravel(getattr(snap, f)) for f, _ in SNAPSHOT_NUMBERS])) != sum(sizes):
            return                              # other joint counts: rosbags every time
        rng = np.random.default_rng(0xC0FFEE)
        probe_vec = rng.uniform(3.0e5, 4.0e5, len(vec))
        fields, i = {}, 0
        for name, n in SNAPSHOT_NUMBERS:
            fields[name] = probe_vec[i:i + n].copy() if n > 1 else float(probe_vec[i])
            i += n
        probe = SimpleNamespace(**fields, time_s=0.0)
        probe_ns = 1_234_567_891 * NS_PER_S + 987_654_321
        probe_msgs = self.messages(probe, probe_ns, probe_vec)
        real_msgs = self.messages(snap, t_ns, vec)
        where = {struct.pack('<d', float(v)): k for k, v in enumerate(probe_vec)}
        for key, msg in real_msgs.items():
            msgtype = msgtypes[key]
            try:
                layout = CdrLayout(self.ts, msgtype, msg)
                probe_layout_values = {p: v for p, _, c, k in numeric_leaves(self.ts, msgtype, probe_msgs[key])
                                       for v in [getattr(c, k) if isinstance(k, str) else c[k]]}
            except (ValueError, KeyError, TypeError):
                continue
            f8_dst, f8_src, int_dst, int_src = [], [], [], []
            for path, slot in zip(layout.f8_paths, layout.f8_index, strict=True):
                k = where.get(struct.pack('<d', float(probe_layout_values[path])))
                if k is not None:
                    f8_dst.append(slot)
                    f8_src.append(k)
            for path, slot in zip(layout.int_paths, layout.int_index, strict=True):
                v = int(probe_layout_values[path])
                if v in (1_234_567_891, 987_654_321):
                    int_dst.append(slot)
                    int_src.append(0 if v == 1_234_567_891 else 1)
            entry = (layout, np.array(f8_dst, dtype=np.int64), np.array(f8_src, dtype=np.int64),
                     np.array(int_dst, dtype=np.int64), np.array(int_src, dtype=np.int64))
            if self._patch(entry, vec, t_ns) == layout.template:
                self.fast[key] = entry
        big = bytearray()
        f8_dst, f8_src, int_dst, int_src = [], [], [], []
        for key in self._keys:
            if key not in self.fast:
                continue
            layout, fd, fs, idst, isrc = self.fast[key]
            big.extend(b'\0' * ((4 - len(big)) % 8))       # (start + 4) % 8 == 0
            start = len(big)
            big.extend(layout.template)
            self.spans.append((key, start, layout.length))
            f8_dst.append((start + 4) // 8 + fd)
            f8_src.append(fs)
            int_dst.append((start + 4) // 4 + idst)
            int_src.append(isrc)
        big.extend(b'\0' * ((-len(big)) % 8))
        self._big = bytes(big)
        if self.spans:
            self._f8_dst, self._f8_src = np.concatenate(f8_dst), np.concatenate(f8_src)
            int_dst, int_src = np.concatenate(int_dst), np.concatenate(int_src)
            self._sec_dst, self._nsec_dst = int_dst[int_src == 0], int_dst[int_src == 1]
            self._buf = bytearray(self._big)
            self._buf_f8, self._buf_u4 = np.frombuffer(self._buf, dtype='<f8'), np.frombuffer(self._buf, dtype='<u4')
            self._view = memoryview(self._buf)

    @staticmethod
    def _patch(entry: tuple[CdrLayout, np.ndarray, np.ndarray, np.ndarray, np.ndarray], vec: np.ndarray,
               t_ns: int) -> bytes:
        layout, f8_dst, f8_src, int_dst, int_src = entry
        stamp = np.array(divmod(t_ns, NS_PER_S), dtype=np.uint32)
        return layout.patch(f8_dst, vec[f8_src], int_dst, stamp[int_src])

    def encode_many(self, vecs: np.ndarray, t_ns: Sequence[int]) -> np.ndarray:
        """(n, ·) uint8 rows: the fast topics' CDR of n snapshots (their :meth:`vectors`, stamps ``t_ns``),
        each topic at its :attr:`spans` in a row (what :meth:`encode` patches for one, for n at once).
        Only after the first :meth:`encode`."""
        rows = np.tile(np.frombuffer(self._big, dtype=np.uint8), (len(vecs), 1))
        rows.view('<f8')[:, self._f8_dst] = vecs[:, self._f8_src]
        sec, nsec = np.divmod(np.asarray(t_ns, dtype=np.int64), NS_PER_S)
        u4 = rows.view('<u4')
        u4[:, self._sec_dst] = sec.astype(np.uint32)[:, None]
        u4[:, self._nsec_dst] = nsec.astype(np.uint32)[:, None]
        return rows

    def encode(self, snap: Any, t_ns: int, msgtypes: Mapping[str, str]) -> list[tuple[str, bytes]]:
        """Return ``[(topic key, CDR bytes)]`` for a snapshot (all published topics and /tf)."""
        vec = self.vector(snap)
        self.last_vector = (snap, vec)
        if not self.learned:
            self._learn(snap, t_ns, vec, msgtypes)
        out: list[tuple[str, bytes]] = []
        if self.spans:            # every patched slot is rewritten each time: the buffer holds this snapshot only
            self._buf_f8[self._f8_dst] = vec[self._f8_src]
            sec, nsec = divmod(t_ns, NS_PER_S)
            self._buf_u4[self._sec_dst] = sec
            self._buf_u4[self._nsec_dst] = nsec
            view = self._view
            out = [(key, bytes(view[start:start + length])) for key, start, length in self.spans]
        if len(out) < len(self._keys):
            slow = self.messages(snap, t_ns, vec)
            out.extend((key, bytes(self.ts.serialize_cdr(slow[key], msgtypes[key])))
                       for key in self._keys if key not in self.fast)
        return out


def _fix_variant(s: Any) -> tuple:
    known = s.status >= 0
    return ('FixSample', s.key, s.frame_id, int(s.status),
            tuple(np.asarray(s.variance_enu_m2, dtype=float).tolist()) if known else ())


def _heading_pieces(s: Any) -> list[float]:
    half = 0.5 * float(s.yaw_rad)
    return [math.sin(half), math.cos(half)]


#: by sample kind (excavator_dynamics.sensors, by its class's name): what decides its CDR layout and constant
#: fields (its template: kind, topic, frame, the numbers that stay put: variances, status), and its numbers
#: the template does not hold, as a list of floats in the order of :data:`_SENSOR_PATHS` (floats: a numpy
#: call costs tens of µs after the physics thread's sleep, docs/performance.md)
_SENSOR_KINDS: dict[str, tuple[Callable[[Any], tuple], Callable[[Any], list[float]]]] = {
    'ImuSample': (lambda s: ('ImuSample', s.key, s.frame_id, s.gyro_variance, s.accel_variance),
                  lambda s: [*np.ravel(s.angular_velocity_rad_s).tolist(),
                             *np.ravel(s.linear_acceleration_m_s2).tolist()]),
    'FixSample': (_fix_variant, lambda s: [float(s.latitude_deg), float(s.longitude_deg), float(s.altitude_m)]),
    'HeadingSample': (lambda s: ('HeadingSample', s.key, s.frame_id, float(s.variance_rad2)), _heading_pieces),
    'ArraySample': (lambda s: ('ArraySample', s.key, tuple(s.names), len(s.values)),
                    lambda s: np.asarray(s.values, dtype=float).reshape(-1).tolist()),
    'PressureSample': (lambda s: ('PressureSample', s.key, s.frame_id, float(s.variance_pa2)),
                       lambda s: [float(s.pressure_pa)]),
}
_VARIANT = {kind: f for kind, (f, _) in _SENSOR_KINDS.items()}
#: the sample times that write their own messages' bytes once taught (SensorEncoder._teach)
_SAMPLE_TIMES = ('ImuSamples', 'GnssSamples')
_PIECES = {kind: f for kind, (_, f) in _SENSOR_KINDS.items()}


def _sensor_variant(sample: Any) -> tuple:
    """What decides a sensor sample's template (:data:`_SENSOR_KINDS`)."""
    try:
        variant = _VARIANT[type(sample).__name__]
    except KeyError:
        raise TypeError(f'unknown sensor sample {type(sample).__name__}') from None
    return variant(sample)


def _sensor_pieces(sample: Any) -> list[float]:
    """The numbers of a sample its template does not hold (:data:`_SENSOR_PATHS`' order)."""
    return _PIECES[type(sample).__name__](sample)


#: the fields each kind patches into its template, in its pieces' order (a JointState: its positions)
_SENSOR_PATHS = {
    'ImuSample': ('angular_velocity.x', 'angular_velocity.y', 'angular_velocity.z', 'linear_acceleration.x',
                  'linear_acceleration.y', 'linear_acceleration.z'),
    'FixSample': ('latitude', 'longitude', 'altitude'),
    'HeadingSample': ('orientation.z', 'orientation.w'),
    'PressureSample': ('fluid_pressure',),
}


class _SensorTemplate(NamedTuple):
    layout: CdrLayout
    f8: np.ndarray          # the patched float64 slots, in the pieces' order
    sec: int                # the stamp's int32/uint32 slots
    nsec: int


class _SensorBlock(NamedTuple):
    """The samples of one release (their variants in order) in one buffer: each fast sample's template at
    ``spans[i]`` (None: rosbags serializes it), the slots of all their pieces and stamps."""

    buf: bytearray
    f8: np.ndarray
    u4: memoryview          # the buffer as uint32 (the stamps: a few, faster one by one than through numpy)
    view: memoryview
    spans: tuple[tuple[int, int] | None, ...]
    f8_dst: np.ndarray
    stamp_dst: tuple[tuple[int, int], ...]     # each patched sample's (sec, nanosec) uint32 slots
    fast: tuple[int, ...]   # the indices of the samples patched


class SensorEncoder:
    """Sensor samples (excavator_dynamics.sensors) -> their topics' CDR bytes, fast: rosbags serializes the
    first sample of each kind, topic and constant fields (:func:`~excavator_dynamics.recording.messages.
    sensor_message`); later ones patch their numbers and stamps into those bytes at the offsets a
    :class:`CdrLayout` found, the samples released together in one numpy assignment.

    Every template's patched bytes are checked against rosbags' own serialization of its first sample; a
    sample whose layout cannot be learned or does not match is serialized by rosbags every time. The bytes
    are rosbags' (canonical CDR, padding zeroed): the same samples give the same bytes. One encoder per
    thread (it patches buffers of its own in place).
    """

    MAX_BLOCKS = 64

    def __init__(self, ts: Typestore) -> None:
        self.ts = ts
        self._templates: dict[tuple, _SensorTemplate | None] = {}
        self._blocks: dict[tuple, _SensorBlock] = {}
        #: the sources told their messages' layout (IMU arrays, GNSS receivers), with the fix statuses told
        self._taught: weakref.WeakKeyDictionary[Any, set[str | None]] = weakref.WeakKeyDictionary()

    def serialize(self, sample: Any) -> bytes:
        """rosbags' serialization of the sample's message (the slow path, and the reference)."""
        from excavator_dynamics.recording.messages import SENSOR_MSGTYPES, sensor_message
        return bytes(self.ts.serialize_cdr(sensor_message(self.ts, sample), SENSOR_MSGTYPES[type(sample).__name__]))

    def _template(self, variant: tuple, sample: Any) -> _SensorTemplate | None:
        from excavator_dynamics.recording.messages import SENSOR_MSGTYPES, sensor_message
        kind = variant[0]
        msgtype = SENSOR_MSGTYPES[kind]
        if sys.byteorder != 'little':       # the stamps are patched through a native uint32 view
            return None
        try:
            layout = CdrLayout(self.ts, msgtype, sensor_message(self.ts, sample))
            n = variant[3] if kind == 'ArraySample' else 0
            paths = tuple(f'position.{i}' for i in range(n)) if kind == 'ArraySample' else _SENSOR_PATHS[kind]
            f8 = np.array([layout.f8_index[layout.f8_paths.index(p)] for p in paths], dtype=np.int64)
            sec = int(layout.int_index[layout.int_paths.index('header.stamp.sec')])
            nsec = int(layout.int_index[layout.int_paths.index('header.stamp.nanosec')])
        except (ValueError, KeyError, TypeError):
            return None
        entry = _SensorTemplate(layout, f8, sec, nsec)
        buf = bytearray(layout.template)
        np.frombuffer(buf, dtype='<f8', count=(layout.length - 4) // 8, offset=4)[f8] = _sensor_pieces(sample)
        sec_v, nsec_v = divmod(int(sample.stamp_ns), NS_PER_S)
        u4 = np.frombuffer(buf, dtype='<u4', count=(layout.length - 4) // 4, offset=4)
        u4[sec], u4[nsec] = sec_v, nsec_v
        return entry if bytes(buf) == self.serialize(sample) else None

    def _block(self, variants: tuple, samples: Sequence[Any]) -> _SensorBlock:
        big = bytearray()
        spans: list[tuple[int, int] | None] = []
        f8_dst, stamp_dst, fast = [], [], []
        for i, (variant, sample) in enumerate(zip(variants, samples, strict=True)):
            if variant not in self._templates:
                self._templates[variant] = self._template(variant, sample)
            entry = self._templates[variant]
            if entry is None:
                spans.append(None)
                continue
            big.extend(b'\0' * ((4 - len(big)) % 8))       # (start + 4) % 8 == 0: the body 8-byte aligned
            start = len(big)
            big.extend(entry.layout.template)
            spans.append((start, start + entry.layout.length))
            f8_dst.append((start + 4) // 8 + entry.f8)
            stamp_dst.append(((start + 4) // 4 + entry.sec, (start + 4) // 4 + entry.nsec))
            fast.append(i)
        big.extend(b'\0' * ((-len(big)) % 8))
        buf = bytearray(big)
        if len(self._blocks) >= self.MAX_BLOCKS:
            self._blocks.clear()
        block = self._blocks[variants] = _SensorBlock(
            buf, np.frombuffer(buf, dtype='<f8'), memoryview(buf).cast('I'), memoryview(buf), tuple(spans),
            np.concatenate(f8_dst) if f8_dst else np.zeros(0, dtype=np.int64), tuple(stamp_dst), tuple(fast))
        return block

    def _teach(self, samples: Any) -> None:
        """Tell the source of a sample time (an IMU array, a GNSS receiver with a fix) where its sample times
        go in their messages' bytes (its ``write_messages``), once: their frames, variances and status stay
        put (a GNSS receiver: once per fix status). Not if a message is one rosbags must serialize."""
        from excavator_dynamics.sensors.messages import MessageLayout
        kind = type(samples).__name__
        source = samples.array if kind == 'ImuSamples' else samples.receiver
        taught = self._taught.setdefault(source, set())
        status = getattr(samples, 'status', None)
        if status in taught:
            return
        taught.add(status)
        listed = list(samples)
        variants = tuple(map(_sensor_variant, listed))
        block = self._blocks.get(variants) or self._block(variants, listed)
        k = len(listed)
        if len(block.fast) != k:
            return
        stamps = np.array(block.stamp_dst, dtype=np.int64).T.copy()
        if kind == 'ImuSamples':            # the numbers in the C order of the (2m, 3) values
            dst = block.f8_dst.reshape(k, 2, 3)     # per sample: angular velocity, linear acceleration
            source.write_messages(MessageLayout(bytes(block.buf), np.ascontiguousarray(dst.transpose(1, 0, 2))
                                                .reshape(-1), stamps, block.spans))  # type: ignore[arg-type]
        else:                               # the numbers in their pieces' order
            source.write_messages(status, MessageLayout(bytes(block.buf), block.f8_dst.copy(), stamps,
                                                        block.spans))  # type: ignore[arg-type]  # all fast

    def encode(self, samples: Sequence[Any]) -> list[tuple[str, bytes]]:
        """``[(topic key, CDR bytes)]`` of samples released together, in their order. A sample time of an IMU
        array (:class:`~excavator_dynamics.sensors.imu.ImuSamples`) or of a GNSS receiver with a fix
        (:class:`~excavator_dynamics.sensors.gnss.GnssSamples`) teaches its source their layout (``_teach``),
        once: its later sample times write their own bytes (``messages``, what the node publishes)."""
        if type(samples).__name__ in _SAMPLE_TIMES:
            self._teach(samples)
            samples = list(samples)
        if not samples:
            return []
        variants = tuple(map(_sensor_variant, samples))
        block = self._blocks.get(variants)
        if block is None:
            block = self._block(variants, samples)
        fast = [samples[i] for i in block.fast] if len(block.fast) < len(samples) else samples
        if fast:
            pieces = _PIECES
            values: list[float] = []
            for s in fast:
                values += pieces[type(s).__name__](s)
            block.f8[block.f8_dst] = values
            u4 = block.u4
            for s, (sec_at, nsec_at) in zip(fast, block.stamp_dst, strict=True):
                u4[sec_at], u4[nsec_at] = divmod(s.stamp_ns, NS_PER_S)
        view = block.view
        return [(s.key, self.serialize(s) if span is None else bytes(view[span[0]:span[1]]))
                for s, span in zip(samples, block.spans, strict=True)]
