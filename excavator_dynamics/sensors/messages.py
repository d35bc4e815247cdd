"""Where a sensor's sample time goes in its messages' bytes: fresh copies of them that the IMUs' compiled call
writes into (:func:`message_chunk`), the GNSS receiver's messages packed from its numbers
(:class:`MessagePacker`). What lets them make their messages (CDR) themselves, as they measure, so that the
node publishes the bytes without a message object or an encoder's call (docs/performance.md). The layout is what
an encoder learned of rosbags' serialization (:class:`~excavator_dynamics.recording.cdr.SensorEncoder`,
which checks it); no ROS import."""
from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any, NamedTuple, overload

import numpy as np

#: sample times whose bytes one buffer holds (allocated at once: a list's pop where a np.empty costs µs
#: after the physics thread's sleep)
CHUNK = 64


class MessageLayout(NamedTuple):
    """A sample time's k messages, laid out in one buffer."""

    template: bytes             # the k messages, each at its span; a length that is a multiple of 8
    f8_dst: np.ndarray          # the float64 slots of the sample time's numbers, in their source's order
    stamp_dst: np.ndarray       # (2, k) the uint32 slots of each message's stamp: seconds, nanoseconds
    spans: tuple[tuple[int, int], ...]      # each message's bytes (start, end) in the buffer


def message_chunk(layout: MessageLayout | None, extra: int = 0
                  ) -> list[tuple[np.ndarray, int, tuple[memoryview, ...] | None]]:
    """:data:`CHUNK` places in one new buffer, each a copy of the layout's template (none: no messages) and
    ``extra`` float64s after it, as (the buffer's float64 view, the place's offset in it (float64s), the
    copy's messages as memoryviews, or None), the first last (pop them). Never reused: a sample time's bytes
    stay its own."""
    template = b'' if layout is None else layout.template
    n = len(template) + 8 * extra
    buf = bytearray((template + bytes(8 * extra)) * CHUNK)
    f8, view = np.frombuffer(buf, dtype='<f8'), memoryview(buf)
    spans = None if layout is None else layout.spans
    rows = [(f8, i * n // 8, None if spans is None else tuple(view[i * n + a:i * n + b] for a, b in spans))
            for i in range(CHUNK)]
    rows.reverse()
    return rows


class MessagePacker:
    """A layout's messages made as bytes from a sample time's numbers and stamp, one ``struct`` call a message:
    the template's constant bytes around the patched fields (where numpy writes into a copy of the template
    cost tens of µs after the physics thread's sleep: what the GNSS receiver uses, docs/performance.md)."""

    def __init__(self, layout: MessageLayout) -> None:
        template, count = layout.template, len(layout.f8_dst)
        sec, nsec = (np.asarray(d, dtype=np.int64) for d in layout.stamp_dst)
        self._packs: list[tuple[Callable[..., bytes], Callable[[list[Any]], tuple[Any, ...]]]] = []
        self._constants: list[bytes] = []
        for k, (start, end) in enumerate(layout.spans):
            # (byte offset, struct code, the value's place in pack()'s list: numbers, then sec, nsec, constants)
            fields = [(4 * int(sec[k]), 'i', count), (4 * int(nsec[k]), 'I', count + 1)]
            fields += [(8 * int(slot), 'd', i) for i, slot in enumerate(layout.f8_dst) if start <= 8 * slot < end]
            fmt, places, at = '<', [], start
            for offset, code, place in sorted(fields) + [(end, '', -1)]:
                if offset > at:             # the constant bytes up to the field
                    fmt += f'{offset - at}s'
                    places.append(count + 2 + len(self._constants))
                    self._constants.append(template[at:offset])
                if code:
                    fmt += code
                    places.append(place)
                    at = offset + struct.calcsize('<' + code)
            self._packs.append((struct.Struct(fmt).pack, itemgetter(*places)))

    def pack(self, numbers: list[float], stamp_ns: int) -> tuple[bytes, ...]:
        """Each message's bytes with ``numbers`` (the layout's f8 slots' order) and the stamp."""
        values = numbers + [stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000] + self._constants
        return tuple([pack(*get(values)) for pack, get in self._packs])


class SampleTime(Sequence[Any]):
    """One sample time of a source (an IMU array, a GNSS receiver): its samples, one a topic of ``keys``,
    made when read (:meth:`_sample`); once the source knows their layout, ``messages``: their bytes (CDR),
    which it wrote as it measured, as memoryviews or bytes (else None), what the node's publication sends
    unless ``published``: the source sent them itself (an IMU array's sinks)."""

    __slots__ = ('keys', 'messages', 'published', 'stamp_ns')

    def __init__(self, keys: tuple[str, ...], stamp_ns: int,
                 messages: tuple[memoryview, ...] | tuple[bytes, ...] | None) -> None:
        self.keys, self.stamp_ns, self.messages = keys, stamp_ns, messages
        self.published = False

    def _sample(self, i: int) -> Any:
        """The sample of topic ``keys[i]`` (0 <= i < len)."""
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self.keys)

    @overload
    def __getitem__(self, i: int) -> Any: ...
    @overload
    def __getitem__(self, i: slice) -> list[Any]: ...

    def __getitem__(self, i: int | slice) -> Any:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        k = len(self.keys)
        if not -k <= i < k:
            raise IndexError(f'{type(self).__name__}: index {i} out of range for {k} samples')
        return self._sample(i % k)

    def __repr__(self) -> str:
        return f'{type(self).__name__}({list(self)!r})'
