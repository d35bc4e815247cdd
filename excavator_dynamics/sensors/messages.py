"""Where a sensor's sample time goes in its messages' bytes, and fresh copies of them to write into: what lets
the IMUs and the GNSS receiver write their messages (CDR) themselves, as they measure, so that the node
publishes the bytes without a message object or an encoder's call (docs/performance.md). The layout is what
an encoder learned of rosbags' serialization (:class:`~excavator_dynamics.recording.cdr.SensorEncoder`,
which checks it); no ROS import."""
from __future__ import annotations

from collections.abc import Sequence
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


def message_chunk(layout: MessageLayout) -> list[tuple[np.ndarray, int, tuple[memoryview, ...]]]:
    """:data:`CHUNK` copies of the layout's template in one new buffer, each as (the buffer's float64 view, the
    copy's offset in it (float64s), the copy's messages as memoryviews), the first last (pop them). Never
    reused: a sample time's bytes stay its own."""
    n = len(layout.template)
    buf = bytearray(layout.template * CHUNK)
    f8, view = np.frombuffer(buf, dtype='<f8'), memoryview(buf)
    rows = [(f8, i * n // 8, tuple(view[i * n + a:i * n + b] for a, b in layout.spans)) for i in range(CHUNK)]
    rows.reverse()
    return rows


class SampleTime(Sequence[Any]):
    """One sample time of a source (an IMU array, a GNSS receiver): its samples, one a topic of ``keys``,
    made when read (:meth:`_sample`); once the source knows their layout, ``messages``: their bytes (CDR),
    which it wrote as it measured, as memoryviews (else None), what the node's publication sends."""

    __slots__ = ('keys', 'messages', 'stamp_ns')

    def __init__(self, keys: tuple[str, ...], stamp_ns: int, messages: tuple[memoryview, ...] | None) -> None:
        self.keys, self.stamp_ns, self.messages = keys, stamp_ns, messages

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
