"""JointState outputs kept serialised and refilled in place, for publishing at a high rate.

Publishing a ``sensor_msgs/JointState`` object costs rclpy a conversion to C and a
serialisation on every call: 6-8 us for an estimator's outputs (most of it for the channel
names, which never change), against under 2 us for publishing bytes that are already
serialised (``Publisher.publish`` accepts ``bytes``). A :class:`SerializedJointStateWriter`
serialises the message of one fixed layout (names and the lengths of position, velocity and
effort) once, with the middleware's own serialiser, finds where the stamp and the values sit
in those bytes (by the XCDR1 layout rules, checked against probe values), keeps only the data
(the serialiser's buffer has slack after it, which a publisher does not send and rosbags
refuses), and then only writes the stamp and the values of each sample into its copy.
Subscribers receive exactly the message an object would give: the writer checks that at
construction by deserialising a refilled buffer, and :func:`joint_state_writer` falls back to
the message object (:class:`beam_msgs_py.contracts.JointStateWriter`) if it does not hold.
"""

from __future__ import annotations

import math
import struct
from typing import Sequence

from beam_msgs_py import contracts
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

_PROBE_SEC = 0x3A5C7E91
_PROBE_NANOSEC = 0x2B4D6F13        # < 1e9


def _cdr_layout(frame_id: str, names: Sequence[str], counts: Sequence[int]
                ) -> tuple[list[int], int]:
    """(offset of the first double of position, velocity, effort; length) of a JointState in
    XCDR1 with its 4-byte encapsulation header: alignment to a field's own size, counted from
    the end of the header; strings as a uint32 length (with the terminating NUL) and bytes."""
    position = 0

    def align(size: int) -> None:
        nonlocal position
        position += -position % size

    position += 8                                           # stamp: int32 sec, uint32 ns
    for text in [frame_id, None, *names]:
        align(4)
        position += 4 if text is None else 4 + len(text.encode()) + 1    # None: names count
    starts = []
    for count in counts:
        align(4)
        position += 4
        if count:
            align(8)
        starts.append(4 + position)
        position += 8 * count
    return starts, 4 + position


def _probe_value(index: int) -> float:
    """Distinct doubles with scattered mantissa bits, easy to find in the serialised bytes."""
    return 1.0 + ((0x9E3779B97F4A7 * (index + 1)) % (1 << 52)) / float(1 << 52)


class LayoutError(RuntimeError):
    """The serialised message does not have the layout the writer relies on."""


class SerializedJointStateWriter:
    """One JointState layout, serialised once; each call writes a sample into the bytes.

    Parameters
    ----------
    topic : TopicContract
        For error messages.
    names : sequence of str
        The channel names (fixed for the writer's life).
    velocity_count, effort_count : int
        Lengths of ``velocity`` and ``effort`` (``position`` has one value per name).

    Raises
    ------
    LayoutError
        The middleware's serialisation is not one this writer can refill (then publish
        message objects instead; :func:`joint_state_writer` does).
    """

    def __init__(self, topic: contracts.TopicContract, names: Sequence[str],
                 velocity_count: int = 0, effort_count: int = 0) -> None:
        self.topic = topic.name
        self.names = tuple(names)
        self.counts = (len(self.names), int(velocity_count), int(effort_count))
        probe = contracts.JointStateWriter(topic.name, self.names)
        values = [_probe_value(i) for i in range(sum(self.counts))]
        runs = self._split(values)
        message = probe(contracts.NANOSECONDS_PER_SECOND * _PROBE_SEC + _PROBE_NANOSEC,
                        runs[0], velocity=runs[1], effort=runs[2])
        data = serialize_message(message)
        if len(data) < 4 or data[1] not in (0, 1):
            raise LayoutError(f'{self.topic}: unknown CDR encapsulation {data[:4].hex()}')
        order = '<' if data[1] == 1 else '>'
        self._stamp = struct.Struct(order + 'iI')
        self._stamp_offset = self._find(data, self._stamp.pack(_PROBE_SEC, _PROBE_NANOSEC))
        offsets = [self._find(data, struct.pack(order + 'd', v)) for v in values]
        # An aligned copy of the bytes, so that each run of doubles is a plain float view.
        shift = (-(offsets[0] if offsets else 0)) % 8
        storage = np.zeros(len(data) + 16, dtype=np.uint8)
        start = (shift - storage.ctypes.data) % 8
        self._buffer = storage[start:start + len(data)]
        self._buffer[:] = np.frombuffer(data, dtype=np.uint8)
        self._runs: list[NDArray[np.float64]] = []
        self._packers: list[tuple[struct.Struct, int]] = []
        starts, self._length = _cdr_layout(message.header.frame_id, self.names, self.counts)
        if self._length > len(data) or self._stamp_offset != 4:
            raise LayoutError(f'{self.topic}: not the XCDR1 layout of a JointState')
        first = 0
        for count, where in zip(self.counts, starts):
            if offsets[first:first + count] != list(range(where, where + 8 * count, 8)):
                raise LayoutError(f'{self.topic}: the values are not where XCDR1 puts them')
            self._runs.append(self._buffer[where:where + 8 * count].view(order + 'f8'))
            self._packers.append((struct.Struct(f'{order}{count}d'), where))
            first += count
        # The middleware's own serialiser leaves slack after the data (8 bytes for two empty
        # fields, say); a publisher sends, and rosbags accepts, only the data.
        self._buffer = self._buffer[:self._length]
        self._check(values)

    @staticmethod
    def _find(data: bytes, pattern: bytes) -> int:
        where = data.find(pattern)
        if where < 0 or data.find(pattern, where + 1) >= 0:
            raise LayoutError('a probe value is not found exactly once in the serialised bytes')
        return where

    def _split(self, values: Sequence[float]) -> list[list[float]]:
        n, v, _ = self.counts
        return [list(values[:n]), list(values[n:n + v]), list(values[n + v:])]

    def _check(self, values: list[float]) -> None:
        """A refilled buffer deserialises to the message an object gives."""
        stamp_ns = 1_234_567_891_011_121_314
        trial = [math.ldexp(v, 3) - 7.0 for v in values]
        runs = self._split(trial)
        sec, nanosec = divmod(stamp_ns, contracts.NANOSECONDS_PER_SECOND)
        self._stamp.pack_into(self._buffer, self._stamp_offset, sec, nanosec)
        for run, items in zip(self._runs, runs):
            run[:] = items
        got = deserialize_message(self._buffer.tobytes(), JointState)
        want = contracts.JointStateWriter(self.topic, self.names)(
            stamp_ns, runs[0], velocity=runs[1], effort=runs[2])
        if got != want:
            raise LayoutError(f'{self.topic}: a refilled buffer does not deserialise to the '
                              'message')
        for run in self._runs:
            run[:] = 0.0

    def __call__(self, stamp_ns: int, values: Sequence[float] | NDArray[np.float64],
                 velocity: Sequence[float] | None = None,
                 effort: Sequence[float] | None = None) -> bytes:
        """The serialised message of sample ``stamp_ns`` [ns]: ``values`` in ``position``,
        and ``velocity`` and ``effort`` (of their fixed lengths) where given."""
        sec, nanosec = divmod(int(stamp_ns), contracts.NANOSECONDS_PER_SECOND)
        self._stamp.pack_into(self._buffer, self._stamp_offset, sec, nanosec)
        for (packer, where), items in zip(self._packers, (values, velocity, effort)):
            if items is None:
                continue
            if isinstance(items, np.ndarray):
                items = items.tolist()
            try:
                packer.pack_into(self._buffer, where, *items)
            except struct.error:
                raise contracts.ContractViolation(
                    f'{self.topic}: {len(items)} values for a field of '
                    f'{packer.size // 8}') from None
        return self._buffer.tobytes()

    def take(self, stamp_ns: int, outputs: NDArray[np.float64],
             columns: Sequence[NDArray[np.intp]]) -> bytes:
        """The serialised message with position, velocity, effort = ``outputs[columns[i]]``
        (one index array per field, of the field's length; all indices valid)."""
        sec, nanosec = divmod(int(stamp_ns), contracts.NANOSECONDS_PER_SECOND)
        self._stamp.pack_into(self._buffer, self._stamp_offset, sec, nanosec)
        for run, index in zip(self._runs, columns):
            if index.size:
                outputs.take(index, out=run, mode='clip')    # no buffering; indices valid
        return self._buffer.tobytes()


class MessageJointStateWriter:
    """:class:`SerializedJointStateWriter`'s interface on a reused message object."""

    def __init__(self, topic: contracts.TopicContract, names: Sequence[str],
                 velocity_count: int = 0, effort_count: int = 0) -> None:
        self._write = topic.writer(names)
        self.names = self._write.names
        self.counts = (len(self.names), int(velocity_count), int(effort_count))

    def __call__(self, stamp_ns: int, values: Sequence[float] | NDArray[np.float64],
                 velocity: Sequence[float] | None = None,
                 effort: Sequence[float] | None = None) -> JointState:
        """The message of sample ``stamp_ns`` [ns] (see :class:`JointStateWriter`)."""
        return self._write(stamp_ns, values, velocity=velocity, effort=effort)

    def take(self, stamp_ns: int, outputs: NDArray[np.float64],
             columns: Sequence[NDArray[np.intp]]) -> JointState:
        """As :meth:`SerializedJointStateWriter.take`."""
        position, velocity, effort = (outputs[index] for index in columns)
        return self._write(stamp_ns, position, velocity=velocity if velocity.size else None,
                           effort=effort if effort.size else None)


def joint_state_writer(topic: contracts.TopicContract, names: Sequence[str] | None = None,
                       velocity_count: int = 0, effort_count: int = 0
                       ) -> SerializedJointStateWriter | MessageJointStateWriter:
    """A :class:`SerializedJointStateWriter` for this layout, or, if the middleware's
    serialisation does not allow it, a :class:`MessageJointStateWriter`. Both return what
    ``Publisher.publish`` takes."""
    if names is None:
        names = topic.channel_names
        if not names:
            raise contracts.ContractViolation(f'{topic.name} has a variable layout: give names')
    try:
        return SerializedJointStateWriter(topic, names, velocity_count, effort_count)
    except LayoutError:
        return MessageJointStateWriter(topic, names, velocity_count, effort_count)
