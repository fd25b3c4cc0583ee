"""A faster MAVLink 2 codec for the messages of every tick: the same bytes and the same message
objects as pymavlink's, in fewer Python steps.

pymavlink decodes and packs in pure Python through generic code (a frame decoded ~11 us, a
message packed and sent ~6.6 us on this host), and a 250 Hz flight moves 3.5 messages to the rig
and 2 to the vehicle every tick, each side taking its turn in lockstep. `FastMAVLink` is a
`pymavlink` `MAVLink` (the same object a `mavutil` connection holds: `speed_up(conn.mav)` turns
one into it) that takes two shortcuts, for messages without arrays or strings (ATTITUDE,
LOCAL_POSITION_NED, NAV_CONTROLLER_OUTPUT, HEARTBEAT, COMMAND_LONG/ACK, SYSTEM_TIME,
SET_POSITION_TARGET_LOCAL_NED, EKF_STATUS_REPORT, ...) on an unsigned link:
- `parse_buffer`: whole unsigned MAVLink 2 frames at the start of a read are checked (CRC with
  the message's CRC extra, as pymavlink checks it) and unpacked through one precompiled
  `struct.Struct` each, into the message class pymavlink would build, with its header, payload,
  CRC and raw bytes set as pymavlink sets them;
- `send`: the payload packed once, trailing zeros cut (MAVLink 2), header and CRC added: the
  bytes pymavlink's `send` writes, with the sequence number counted the same way.
Anything else -- a signed link (signing is pymavlink's, untouched), a message with arrays or
strings (BATTERY_STATUS, PARAM_VALUE, STATUSTEXT, ...), a frame split across reads, a bad CRC,
garbage between frames -- goes through pymavlink's own code, so robustness and signing are
exactly pymavlink's. tests/mavlink/test_codec.py checks both paths give the same bytes and fields.
"""

from __future__ import annotations

import struct
import sys
from operator import attrgetter, itemgetter
from typing import TYPE_CHECKING, Any

from esm.rigs.mavlink.wire import mav

_mcrf4xx: Any
try:
    import fastcrc.crc16 as _fastcrc  # pymavlink's own CRC backend (a dependency of it)

    _mcrf4xx = _fastcrc.mcrf4xx
except ImportError:  # pragma: no cover - pymavlink then computes CRCs in Python; so do we
    _mcrf4xx = None

_MARKER = 0xFD
_new = object.__new__
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def _crc(data: bytes, extra: int) -> int:
    if _mcrf4xx is not None:
        return int(_mcrf4xx(data + bytes((extra,)), 0xFFFF))
    c = mav.x25crc(data)
    c.accumulate(bytes((extra,)))
    return int(c.crc)


class _Spec:
    """How one message class is decoded and packed on the fast path."""

    __slots__ = ("cls", "extra", "get", "msg_id", "names", "pack", "size", "template", "unpack", "wire")

    def __init__(self, cls: Any):
        self.cls = cls
        self.msg_id = int(cls.id)
        self.extra = int(cls.crc_extra)
        self.size = cls.unpacker.size
        self.unpack = cls.unpacker.unpack
        self.pack = cls.unpacker.pack
        self.names = tuple(cls.ordered_fieldnames)  # the wire's order: what `unpack` returns
        self.get = attrgetter(*self.names)
        #: the constructor's arguments (`cls.fieldnames` order) in the wire's order
        self.wire = itemgetter(*(list(cls.fieldnames).index(n) for n in self.names))
        # what the class's constructor sets besides the fields and what decoding overwrites
        proto = cls(*[0] * len(self.names))
        self.template = {k: v for k, v in vars(proto).items()
                         if k.startswith("_") and k not in ("_header", "_payload", "_msgbuf", "_crc")}


def _fast_spec(cls: Any) -> _Spec | None:
    """A spec for classes without arrays or strings (the others keep pymavlink's path)."""
    if any(n != 1 for n in cls.lengths) or any(t.startswith("char") for t in cls.fieldtypes):
        return None
    if len(cls.ordered_fieldnames) < 2:
        return None  # attrgetter of one name returns a value, not a tuple
    return _Spec(cls)


_BY_CLASS: dict[type, _Spec | None] = {}


def _spec_for_class(cls: type) -> _Spec | None:
    try:
        return _BY_CLASS[cls]
    except KeyError:
        spec = _BY_CLASS[cls] = _fast_spec(cls) if getattr(cls, "unpacker", None) is not None else None
        return spec


if TYPE_CHECKING:
    _Base = mav.MAVLink  # what the mixin is mixed into (for the type checker)
else:
    _Base = object


class _Fast(_Base):  # type: ignore[misc,valid-type]
    """The fast paths of the module docstring, mixed into a dialect's `MAVLink` class
    (`fast_class`): the messages are decoded into that dialect's classes."""

    seq: int  # pymavlink's: the next outgoing sequence number
    _dialect: Any  # the dialect module (its mavlink_map, MAVLink_header)
    _by_id: dict[int, _Spec | None]

    def _spec_for_id(self, msg_id: int) -> _Spec | None:
        try:
            return self._by_id[msg_id]
        except KeyError:
            cls = self._dialect.mavlink_map.get(msg_id)
            spec = self._by_id[msg_id] = None if cls is None else _spec_for_class(cls)
            return spec

    def parse_buffer(self, s: Any) -> list[Any] | None:
        if self.buf_len() or self.signing.secret_key is not None:
            return super().parse_buffer(s)  # type: ignore[no-any-return]
        out: list[Any] = []
        i, n = 0, len(s)
        while n - i >= 12 and s[i] == _MARKER and s[i + 2] == 0:  # whole, unsigned MAVLink 2 frames
            end = i + 12 + s[i + 1]
            if end > n:
                break
            spec = self._spec_for_id(s[i + 7] | (s[i + 8] << 8) | (s[i + 9] << 16))
            if spec is None or _crc(bytes(s[i + 1:end - 2]), spec.extra) != s[end - 2] | (s[end - 1] << 8):
                break  # pymavlink's path from here: its decoding, its BAD_DATA
            payload = bytes(s[i + 10:end - 2])
            t = spec.unpack(payload + bytes(spec.size - len(payload)) if len(payload) < spec.size else payload)
            m = _new(spec.cls)  # the object the class's constructor builds, without its throw-away header
            d = m.__dict__
            d.update(spec.template)
            d.update(zip(spec.names, t, strict=True))
            d["_msgbuf"] = buf = bytearray(s[i:end])
            d["_payload"] = buf[6:-2]  # as pymavlink's decode sets it
            d["_crc"] = buf[-2] | (buf[-1] << 8)
            d["_header"] = self._dialect.MAVLink_header(spec.msg_id, 0, s[i + 3], s[i + 1], s[i + 4], s[i + 5],
                                                        s[i + 6])
            out.append(m)
            i = end
        if i:
            self.total_bytes_received += i
            self.total_packets_received += len(out)
        if i < n:
            rest = super().parse_buffer(s[i:])
            if rest:
                out.extend(rest)
        return out or None

    def send(self, mavmsg: Any, force_mavlink1: bool = False) -> None:
        spec = _spec_for_class(type(mavmsg))
        if spec is None or force_mavlink1 or self.signing.sign_outgoing or self.send_callback is not None:
            super().send(mavmsg, force_mavlink1=force_mavlink1)
            return
        payload, crc, head = self._frame(spec, spec.pack(*spec.get(mavmsg)))
        mavmsg._payload, mavmsg._crc = payload, crc
        mavmsg._header = self._dialect.MAVLink_header(spec.msg_id, 0, 0, len(payload), head[4], self.srcSystem,
                                                      self.srcComponent)
        buf = head + payload + _CRC.pack(crc)
        mavmsg._msgbuf = bytearray(buf)
        self.file.write(buf)

    def send_fields(self, cls: Any, *fields: Any) -> None:
        """Write what `self.send(cls(*fields))` writes (`fields` in the constructor's order), without
        building the message object: for what the link sends every tick (SYSTEM_TIME,
        SET_POSITION_TARGET_LOCAL_NED, the vehicle's telemetry)."""
        spec = _spec_for_class(cls)
        if spec is None or self.signing.sign_outgoing or self.send_callback is not None:
            self.send(cls(*fields))
            return
        payload, crc, head = self._frame(spec, spec.pack(*spec.wire(fields)))
        self.file.write(head + payload + _CRC.pack(crc))

    def _frame(self, spec: _Spec, payload: bytes) -> tuple[bytes, int, bytes]:
        """The trimmed payload, CRC and header of the next unsigned MAVLink 2 frame (counted)."""
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:  # MAVLink 2 cuts trailing zeros (pymavlink's rule)
            plen -= 1
        payload = payload[:plen]
        head = _HEADER.pack(_MARKER, plen, 0, 0, self.seq, self.srcSystem, self.srcComponent,
                            spec.msg_id & 0xFFFF, spec.msg_id >> 16)
        crc = _crc(head[1:] + payload, spec.extra)
        self.seq = (self.seq + 1) % 256
        self.total_packets_sent += 1
        self.total_bytes_sent += len(head) + plen + 2
        return payload, crc, head


_FAST_CLASSES: dict[type, type] = {}


def fast_class(base: type) -> type:
    """`base` (a dialect's `MAVLink` class) with the fast paths: one class per dialect."""
    if issubclass(base, _Fast):
        return base
    cls = _FAST_CLASSES.get(base)
    if cls is None:
        dialect = sys.modules[base.__module__]
        cls = _FAST_CLASSES[base] = type(f"Fast{base.__name__}", (_Fast, base),
                                         {"_dialect": dialect, "_by_id": {}, "__module__": __name__})
    return cls


#: the fast `MAVLink` of esm's dialect (`esm.rigs.mavlink.wire.mav`: ardupilotmega), as `esm sim-vehicle` uses
FastMAVLink: Any = fast_class(mav.MAVLink)


def speed_up(m: Any) -> Any:
    """Give pymavlink's `MAVLink` object `m` (e.g. a `mavutil` connection's `.mav`, whatever its
    dialect: mavutil's default is `all`) the fast paths in place, keeping its state (sequence,
    signing, buffers); returns it."""
    m.__class__ = fast_class(type(m))
    return m
