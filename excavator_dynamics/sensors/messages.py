"""Where a sensor's sample time goes in its messages' bytes, and fresh copies of them to write into: what lets
the IMUs and the GNSS receiver write their messages (CDR) themselves, as they measure, so that the node
publishes the bytes without a message object or an encoder's call (docs/performance.md). The layout is what
an encoder learned of rosbags' serialization (:class:`~excavator_dynamics.recording.cdr.SensorEncoder`,
which checks it); no ROS import."""
from __future__ import annotations

from typing import NamedTuple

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
