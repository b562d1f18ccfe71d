"""Serialised JointState (and Clock) messages packed and read by one ``struct`` call each, for
publishing and taking them at the sample rate.

Publishing a JointState object costs rclpy a conversion to C and a serialisation per call
(6-8 us for an estimator's outputs, mostly the channel names, which never change);
``Publisher.publish`` also takes bytes that are already serialised (under 2 us). A
:class:`SerializedJointStateWriter` serialises one fixed layout once with the middleware's
own serialiser, locates the stamp and the values in those bytes (XCDR1 layout rules, checked
against probe values) and packs each sample between the constant pieces (0.3 us for 18
numbers). It checks at construction that its bytes are the middleware's and deserialise to
the message an object gives; :func:`joint_state_writer` falls back to the message object
(:class:`beam_msgs_py.contracts.JointStateWriter`) where they are not.
:func:`bytes_publisher` hands the bytes to the publisher's middleware handle;
:class:`ClockWriter` packs /clock.

The other way, :class:`SerializedJointStateReader` reads stamp and values from the bytes of a
raw subscription (about 1 us against 13 us for rclpy's conversion), and :class:`TopicReader`
is a contract's ``decode`` on bytes, falling back to deserialising anything else;
:class:`StampReader` reads only the stamp, of any layout.
"""

from __future__ import annotations

import math
from operator import itemgetter
import struct
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from beam_msgs_py import contracts

_PROBE_SEC = 0x3A5C7E91
_PROBE_NANOSEC = 0x2B4D6F13        # < 1e9
_PROBE_STAMP_NS = contracts.NANOSECONDS_PER_SECOND * _PROBE_SEC + _PROBE_NANOSEC
_CDR_LE = b'\0\1'
"""The encapsulation identifier of little-endian XCDR1 (plain CDR)."""
_CDR_LE_HEADER = _CDR_LE + b'\0\0'
"""Its whole encapsulation header (the options are 0)."""


def _cdr_layout(frame_id: str, names: Sequence[str], counts: Sequence[int]
                ) -> tuple[list[int], int, list[int]]:
    """(offset of the first double of position, velocity, effort; length; offsets of the
    padding bytes) of a JointState in XCDR1 with its 4-byte encapsulation header: alignment to
    a field's own size, counted from the end of the header; strings as a uint32 length (with
    the terminating NUL) and bytes."""
    position = 0
    padding: list[int] = []

    def align(size: int) -> None:
        nonlocal position
        gap = -position % size
        padding.extend(range(4 + position, 4 + position + gap))
        position += gap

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
    return starts, 4 + position, padding


def _probe_value(index: int) -> float:
    """Distinct doubles with scattered mantissa bits, easy to find in the serialised bytes."""
    return 1.0 + ((0x9E3779B97F4A7 * (index + 1)) % (1 << 52)) / float(1 << 52)


class LayoutError(RuntimeError):
    """The serialised message does not have the layout the writer relies on."""


#: Indices into a row, one sequence (or integer array) per field: position, velocity, effort.
Columns = Sequence[Sequence[int] | NDArray[np.intp]]


def _checked_columns(topic: str, counts: Sequence[int], columns: Columns,
                     row_length: int) -> list[list[int]]:
    """The columns of a taker as lists of ints: one per field, of the field's length, each
    index within rows of ``row_length`` values."""
    picked = [[int(i) for i in index] for index in columns]
    if [len(index) for index in picked] != list(counts):
        raise contracts.ContractViolation(
            f'{topic}: columns of lengths {[len(i) for i in picked]} for fields of '
            f'{list(counts)}')
    if any(not 0 <= i < row_length for index in picked for i in index):
        raise contracts.ContractViolation(f'{topic}: a column outside rows of {row_length} values')
    return picked


class _Layout:
    """One JointState layout (names, the lengths of position, velocity and effort) and the
    middleware's serialisation of a probe message of it, which writers and readers are built
    from and checked against."""

    def __init__(self, topic: contracts.TopicContract, names: Sequence[str],
                 velocity_count: int = 0, effort_count: int = 0) -> None:
        self.topic = topic.name
        self.names = tuple(names)
        self.counts = (len(self.names), int(velocity_count), int(effort_count))
        self._probe_values = [_probe_value(i) for i in range(sum(self.counts))]
        runs = self._split(self._probe_values)
        self._probe_message = contracts.JointStateWriter(topic.name, self.names)(
            _PROBE_STAMP_NS, runs[0], velocity=runs[1], effort=runs[2])
        self._probe_data = data = serialize_message(self._probe_message)
        if len(data) < 4 or data[1] not in (0, 1):
            raise LayoutError(f'{self.topic}: unknown CDR encapsulation {data[:4].hex()}')
        self._order = '<' if data[1] == 1 else '>'

    def _split(self, values: Sequence[float]) -> list[list[float]]:
        n, v, _ = self.counts
        return [list(values[:n]), list(values[n:n + v]), list(values[n + v:])]


class SerializedJointStateWriter(_Layout):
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
        The middleware's serialisation is not one this writer can pack (then publish
        message objects instead; :func:`joint_state_writer` does).
    """

    returns_bytes = True
    """What a call returns: serialised bytes (for :func:`bytes_publisher`)."""

    def __init__(self, topic: contracts.TopicContract, names: Sequence[str],
                 velocity_count: int = 0, effort_count: int = 0) -> None:
        super().__init__(topic, names, velocity_count, effort_count)
        values, runs, message, data = (self._probe_values, self._split(self._probe_values),
                                       self._probe_message, self._probe_data)
        order = self._order
        stamp = struct.Struct(order + 'iI')
        stamp_offset = self._find(data, stamp.pack(_PROBE_SEC, _PROBE_NANOSEC))
        offsets = [self._find(data, struct.pack(order + 'd', v)) for v in values]
        starts, self._length, padding = _cdr_layout(message.header.frame_id, self.names,
                                                    self.counts)
        if self._length > len(data) or stamp_offset != 4:
            raise LayoutError(f'{self.topic}: not the XCDR1 layout of a JointState')
        # The middleware's serialiser leaves the padding uninitialised (it differed from one
        # process to the next); zeroed, the same sample gives the same bytes in every run.
        zeroed = bytearray(data)
        for index in padding:
            zeroed[index] = 0
        data = bytes(zeroed)
        # One struct for the whole message: the constant bytes (encapsulation header; frame
        # id, names and position count; velocity count; effort count; whatever follows the
        # data, nothing for XCDR1) as strings, with the stamp and the three runs of doubles
        # between them. The middleware's own serialiser leaves slack after the data (8 bytes
        # for two empty fields, say); a publisher sends, and rosbags accepts, only the data.
        cuts = [0, stamp_offset, stamp_offset + stamp.size]
        first = 0
        for count, where in zip(self.counts, starts):
            if offsets[first:first + count] != list(range(where, where + 8 * count, 8)):
                raise LayoutError(f'{self.topic}: the values are not where XCDR1 puts them')
            cuts += [where, where + 8 * count]
            first += count
        cuts.append(self._length)
        self._head = data[cuts[0]:cuts[1]]
        self._pieces = [data[cuts[i]:cuts[i + 1]] for i in range(2, len(cuts), 2)]
        self._pack = struct.Struct(order + f'{len(self._head)}siI' + ''.join(
            f'{len(piece)}s{count}d' for piece, count in zip(self._pieces, self.counts))
            + f'{len(self._pieces[-1])}s').pack
        self._fields: list[Sequence[float]] = [[0.0] * count for count in self.counts]
        if self(_PROBE_STAMP_NS, runs[0], velocity=runs[1], effort=runs[2]) != data[:self._length]:
            raise LayoutError(f'{self.topic}: packing the probe does not give its bytes')
        self._check(values)

    @staticmethod
    def _find(data: bytes, pattern: bytes) -> int:
        where = data.find(pattern)
        if where < 0 or data.find(pattern, where + 1) >= 0:
            raise LayoutError('a probe value is not found exactly once in the serialised bytes')
        return where

    def _check(self, values: list[float]) -> None:
        """Packed bytes of other values deserialise to the message an object gives (byte
        for byte they may differ from the middleware's own serialisation in the padding,
        which is not initialised)."""
        stamp_ns = 1_234_567_891_011_121_314
        trial = [math.ldexp(v, 3) - 7.0 for v in values]
        runs = self._split(trial)
        want = contracts.JointStateWriter(self.topic, self.names)(
            stamp_ns, runs[0], velocity=runs[1], effort=runs[2])
        packed = self(stamp_ns, runs[0], velocity=runs[1], effort=runs[2])
        self._fields = [[0.0] * count for count in self.counts]
        if deserialize_message(packed, JointState) != want:
            raise LayoutError(f'{self.topic}: packed bytes are not the serialised message')

    def __call__(self, stamp_ns: int, values: Sequence[float] | NDArray[np.float64],
                 velocity: Sequence[float] | NDArray[np.float64] | None = None,
                 effort: Sequence[float] | NDArray[np.float64] | None = None) -> bytes:
        """The serialised message of sample ``stamp_ns`` [ns]: ``values`` in ``position``,
        and ``velocity`` and ``effort`` (of their fixed lengths) where given; a field not
        given repeats its last values (zeros at first)."""
        sec, nanosec = divmod(int(stamp_ns), contracts.NANOSECONDS_PER_SECOND)
        fields = self._fields
        for field, (items, count) in enumerate(zip((values, velocity, effort), self.counts)):
            if items is None:
                continue
            if isinstance(items, np.ndarray):
                items = items.tolist()
            if len(items) != count:
                raise contracts.ContractViolation(
                    f'{self.topic}: {len(items)} values for a field of {count}')
            fields[field] = tuple(items)
        pieces = self._pieces
        return self._pack(self._head, sec, nanosec, pieces[0], *fields[0], pieces[1],
                          *fields[1], pieces[2], *fields[2], pieces[3])

    def taker(self, columns: Columns, row_length: int
              ) -> Callable[[int, list[float]], bytes]:
        """A function ``(stamp_ns, row) -> bytes`` for rows (lists of ``row_length`` floats):
        position, velocity, effort = ``row[columns[i]]`` (one index sequence per field, of
        the field's length). Picking and packing are one C call each."""
        picked = _checked_columns(self.topic, self.counts, columns, row_length)
        # The constant pieces go after the row, where negative indices pick them.
        order = [-4, *picked[0], -3, *picked[1], -2, *picked[2], -1]
        pick = itemgetter(*order)
        pack, head, pieces = self._pack, self._head, list(self._pieces)
        divide = divmod
        per_second = contracts.NANOSECONDS_PER_SECOND

        def take(stamp_ns: int, row: list[float]) -> bytes:
            if len(row) != row_length:
                raise contracts.ContractViolation(
                    f'{self.topic}: a row of {len(row)} values, {row_length} expected')
            sec, nanosec = divide(stamp_ns, per_second)
            return pack(head, sec, nanosec, *pick(row + pieces))
        return take

    def take(self, stamp_ns: int, outputs: NDArray[np.float64],
             columns: Sequence[NDArray[np.intp]]) -> bytes:
        """The serialised message with position, velocity, effort = ``outputs[columns[i]]``
        (one index array per field, of the field's length; all indices valid). For many
        samples of one layout, :meth:`taker` is faster."""
        row = np.asarray(outputs, dtype=float).reshape(-1).tolist()
        return self.taker(columns, len(row))(int(stamp_ns), row)


class MessageJointStateWriter:
    """:class:`SerializedJointStateWriter`'s interface on a reused message object."""

    returns_bytes = False

    def __init__(self, topic: contracts.TopicContract, names: Sequence[str],
                 velocity_count: int = 0, effort_count: int = 0) -> None:
        self._write = topic.writer(names)
        self.topic_name = topic.name
        self.names = self._write.names
        self.counts = (len(self.names), int(velocity_count), int(effort_count))

    def __call__(self, stamp_ns: int, values: Sequence[float] | NDArray[np.float64],
                 velocity: Sequence[float] | NDArray[np.float64] | None = None,
                 effort: Sequence[float] | NDArray[np.float64] | None = None) -> JointState:
        """The message of sample ``stamp_ns`` [ns] (see :class:`JointStateWriter`)."""
        return self._write(stamp_ns, values, velocity=velocity, effort=effort)

    def taker(self, columns: Columns, row_length: int
              ) -> Callable[[int, list[float]], JointState]:
        """As :meth:`SerializedJointStateWriter.taker`."""
        picked = [np.array(index, dtype=np.intp) for index in _checked_columns(
            self.topic_name, self.counts, columns, row_length)]

        def take(stamp_ns: int, row: list[float]) -> JointState:
            if len(row) != row_length:
                raise contracts.ContractViolation(
                    f'{self.topic_name}: a row of {len(row)} values, {row_length} expected')
            return self.take(stamp_ns, np.array(row), picked)
        return take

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


def bytes_publisher(publisher: Any, writer: Any) -> Callable[[Any], None]:
    """The fastest way to publish what ``writer`` returns on ``publisher``.

    For serialised bytes that is the publisher's middleware handle (``publish_raw``), which
    skips ``Publisher.publish``'s type checks and its context manager on the handle (0.8 us
    of the 1.7 us of a publish without subscribers); message objects, or an rclpy without
    that handle method, go through ``Publisher.publish``. Call it only while the node is
    alive (a destroyed handle raises instead of publishing).
    """
    raw = getattr(getattr(publisher, 'handle', None), 'publish_raw', None)
    publish: Callable[[Any], None] = (
        raw if getattr(writer, 'returns_bytes', False) and callable(raw) else publisher.publish)
    return publish


def _cdr_reading_format(frame_id: str, names: Sequence[str], counts: Sequence[int],
                        order: str) -> tuple[str, list[object], list[int], list[int]]:
    """The struct format of a whole JointState of this layout in XCDR1 (as
    :func:`_cdr_layout` lays it out; padding skipped), with what it unpacks to: the constant
    fields (None where the stamp and the values stand), and the indices of the stamp (sec,
    nanosec) and of the doubles in the unpacked tuple."""
    parts = [order, '2s2x']                   # encapsulation kind; the options are ignored
    constants: list[object] = [b'\0\1' if order == '<' else b'\0\0']
    position = 0

    def align(size: int) -> None:
        nonlocal position
        pad = -position % size
        if pad:
            parts.append(f'{pad}x')
        position += pad

    parts.append('iI')
    constants += [None, None]
    stamp = [1, 2]
    position += 8
    for text in [frame_id, None, *names]:
        align(4)
        if text is None:                      # the names count
            parts.append('I')
            constants.append(len(names))
            position += 4
            continue
        encoded = text.encode() + b'\0'
        parts.append(f'I{len(encoded)}s')
        constants += [len(encoded), encoded]
        position += 4 + len(encoded)
    values: list[int] = []
    for count in counts:
        align(4)
        parts.append('I')
        constants.append(count)
        position += 4
        if count:
            align(8)
            parts.append(f'{count}d')
            values += range(len(constants), len(constants) + count)
            constants += [None] * count
            position += 8 * count
    return ''.join(parts), constants, stamp, values


class SerializedJointStateReader(_Layout):
    """Reads the stamp and the values of JointState bytes of one fixed layout with one
    ``struct`` call, without building a message object (the middleware's conversion to a
    Python JointState costs about 13 us for a three-channel measurement).

    ``reader(data)`` returns ``(stamp_ns, values)`` (values: the position, velocity and
    effort numbers in order, a tuple of floats), or None when the bytes are not a message of
    this layout (another length, encapsulation, frame id, names or counts): then deserialise
    them and take the general path. Padding bytes are not read (a serialiser leaves them as
    they were), and neither are the encapsulation options.

    Raises
    ------
    LayoutError
        The middleware's serialisation of a probe message does not read back as it should.
    """

    def __init__(self, topic: contracts.TopicContract, names: Sequence[str],
                 velocity_count: int = 0, effort_count: int = 0) -> None:
        super().__init__(topic, names, velocity_count, effort_count)
        layout, constants, stamp, numbers = _cdr_reading_format(
            self._probe_message.header.frame_id, self.names, self.counts, self._order)
        self._struct = struct.Struct(layout)
        self.length = self._struct.size
        self._unpack = self._struct.unpack_from
        fixed = [i for i, value in enumerate(constants) if value is not None]
        self._fixed = itemgetter(*fixed)
        self._expected = tuple(constants[i] for i in fixed)
        self._stamp = itemgetter(*stamp)
        self._numbers = itemgetter(*numbers) if len(numbers) > 1 else (
            (lambda row, i=numbers[0]: (row[i],)) if numbers else (lambda row: ()))
        if self(self._probe_data[:self.length]) != (_PROBE_STAMP_NS,
                                                      tuple(self._probe_values)):
            raise LayoutError(f'{self.topic}: the serialised probe does not read back')

    def __call__(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp_ns, values) of ``data``, or None if it is not a message of this layout."""
        if len(data) != self.length:
            return None
        row = self._unpack(data)
        if self._fixed(row) != self._expected:
            return None
        sec, nanosec = self._stamp(row)
        return sec * contracts.NANOSECONDS_PER_SECOND + nanosec, self._numbers(row)


def joint_state_reader(topic: contracts.TopicContract, names: Sequence[str] | None = None,
                       velocity_count: int = 0, effort_count: int = 0
                       ) -> SerializedJointStateReader | None:
    """A :class:`SerializedJointStateReader` for this layout (the contract's channels by
    default), or None if the middleware's serialisation does not allow one (then subscribe
    to message objects)."""
    if names is None:
        names = topic.channel_names
    try:
        return SerializedJointStateReader(topic, names, velocity_count, effort_count)
    except LayoutError:
        return None


class TopicReader:
    """``contract.decode`` for a fixed-layout JointState topic whose subscription delivers
    bytes (``raw``): a message of the contract's layout with finite values is read by one
    struct call (:class:`SerializedJointStateReader`), anything else is deserialised and
    decoded by the contract, with its errors. Subscribe with ``raw=reader.raw``."""

    def __init__(self, topic: contracts.TopicContract) -> None:
        self.contract = topic
        self._read = joint_state_reader(topic)
        self.raw = self._read is not None

    def message(self, msg: Any) -> Any:
        """The message object of ``msg`` (deserialised if it is bytes)."""
        if msg.__class__ is bytes:
            return deserialize_message(msg, self.contract.msg_type)
        return msg

    def decode(self, msg: Any) -> tuple[int, Sequence[float] | NDArray[np.float64]]:
        """(stamp_ns, values) of a message or its bytes; raises as ``contract.decode``."""
        if msg.__class__ is bytes:
            read = None if self._read is None else self._read(msg)
            if read is not None:
                values = read[1]
                if -math.inf < sum(values) < math.inf or all(map(math.isfinite, values)):
                    return read
            msg = deserialize_message(msg, self.contract.msg_type)
        return self.contract.decode(msg)


class StampReader:
    """The header stamp [ns] of a JointState of any layout, read from the bytes of a raw
    subscription by one struct call (rclpy's conversion of a message with a dozen channels
    costs about 50 us, most of it the names): for a node that wants only to know which
    sample a message answers. ``raw`` is False where the middleware's bytes of a probe do not
    put the stamp where XCDR1 does; message objects and other bytes are read as objects."""

    def __init__(self) -> None:
        self._unpack = struct.Struct('<iI').unpack_from
        probe = JointState()
        probe.header.stamp = contracts.stamp_from_ns(_PROBE_STAMP_NS)
        data = serialize_message(probe)
        self.raw = data[:2] == _CDR_LE and self._unpack(data, 4) == (_PROBE_SEC, _PROBE_NANOSEC)

    def __call__(self, msg: Any) -> int:
        """The header stamp of ``msg`` (a JointState or its serialised bytes) [ns]."""
        if msg.__class__ is bytes:
            if msg[:2] == _CDR_LE and len(msg) >= 12:
                sec, nanosec = self._unpack(msg, 4)
                return int(contracts.NANOSECONDS_PER_SECOND * sec + nanosec)
            msg = deserialize_message(msg, JointState)
        return contracts.stamp_to_ns(msg.header.stamp)


class ClockWriter:
    """rosgraph_msgs/Clock of a stamp: its 12 serialised bytes packed by one struct call
    (1 us with the publish, 6.4 us as a message object), or the message object where the
    middleware's serialisation of a probe is not the XCDR1 one packed here."""

    def __init__(self) -> None:
        self._pack = struct.Struct('<4siI').pack
        probe = self._pack(_CDR_LE_HEADER, _PROBE_SEC, _PROBE_NANOSEC)
        self.returns_bytes = serialize_message(contracts.clock_message(_PROBE_STAMP_NS)) == probe

    def __call__(self, stamp_ns: int) -> Any:
        """The clock message of ``stamp_ns`` [ns] (bytes where ``returns_bytes``)."""
        if not self.returns_bytes:
            return contracts.clock_message(stamp_ns)
        sec, nanosec = divmod(int(stamp_ns), contracts.NANOSECONDS_PER_SECOND)
        return self._pack(_CDR_LE_HEADER, sec, nanosec)
