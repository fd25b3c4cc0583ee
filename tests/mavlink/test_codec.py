"""esm.rigs.mavlink.codec: the fast paths give pymavlink's bytes and pymavlink's messages, and
everything they do not take (arrays, strings, signing, split frames, garbage) is pymavlink's."""

from __future__ import annotations

from typing import Any

from esm.rigs.mavlink.codec import FastMAVLink, speed_up
from esm.rigs.mavlink.wire import mav


class _Sink:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


def _messages() -> list[Any]:
    return [mav.MAVLink_attitude_message(123456, 0.1, -0.2, 3.0, 0.01, -0.02, 0.0),
            mav.MAVLink_local_position_ned_message(4, 0.5, -0.25, -0.3, 0.0, 0.0, 0.0),  # trailing zeros cut
            mav.MAVLink_nav_controller_output_message(1.5, -2.5, 3, -4, 5, 0.25, 0.0, 0.0),  # reordered fields
            mav.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190),  # extension fields
            mav.MAVLink_system_time_message(0, 8),
            mav.MAVLink_heartbeat_message(13, 3, 89, 4, 4, 3),
            mav.MAVLink_set_position_target_local_ned_message(8, 1, 1, 1, 0b100111111000, 0.1, 0.2, -0.3,
                                                              0, 0, 0, 0, 0, 0, 1.0, 0),
            mav.MAVLink_battery_status_message(0, 0, 0, 32767, [24000] + [65535] * 9, 150, -1, -1, 100),  # array
            mav.MAVLink_statustext_message(6, b"Arming motors"),  # string
            mav.MAVLink_param_value_message(b"PID_RLL_P", 555.5, 9, 30, 0)]


def _encode(cls: type, key: bytes | None = None) -> bytes:
    sink = _Sink()
    m = cls(sink, srcSystem=1, srcComponent=1)
    if key is not None:
        m.signing.secret_key, m.signing.sign_outgoing, m.signing.timestamp = key, True, 1
    for msg in _messages() * 2:  # twice: the sequence numbers wrap the same way
        m.send(msg)
    return bytes(sink.data)


def _fields(msgs: list[Any]) -> list[tuple[Any, ...]]:
    return [(type(m), m.to_dict(), bytes(m.get_msgbuf()), m.get_seq(), m.get_srcSystem(), m.get_srcComponent(),
             m.get_crc()) for m in msgs]


def _parse(cls: type, data: bytes, chunks: int = 1, key: bytes | None = None) -> list[Any]:
    p = cls(None)
    p.robust_parsing = True
    if key is not None:
        p.signing.secret_key = key
    out: list[Any] = []
    step = max(1, len(data) // chunks)
    for i in range(0, len(data), step):
        out.extend(p.parse_buffer(data[i:i + step]) or ())
    return out


def test_the_same_bytes_and_messages_as_pymavlink() -> None:
    data = _encode(FastMAVLink)
    assert data == _encode(mav.MAVLink)
    ref = _parse(mav.MAVLink, data)
    assert len(ref) == 20 and _fields(_parse(FastMAVLink, data)) == _fields(ref)
    # frames split across reads (the fast path stops, pymavlink's buffer takes over), garbage between
    for chunks in (7, 33):
        assert _fields(_parse(FastMAVLink, data, chunks)) == _fields(ref)
    noisy = b"\x00\x13junk" + data[:40] + b"\xfd\x05garbage" + data[40:]
    names = [type(m).__name__ for m in _parse(mav.MAVLink, noisy)]
    assert [type(m).__name__ for m in _parse(FastMAVLink, noisy)] == names and "MAVLink_bad_data" in names
    corrupt = bytearray(data)
    corrupt[15] ^= 0xFF  # inside the first ATTITUDE's payload: its CRC fails, as pymavlink finds
    got = _parse(FastMAVLink, bytes(corrupt))
    assert got[0].get_type() == "BAD_DATA" and _fields(got[1:]) == _fields(_parse(mav.MAVLink, bytes(corrupt))[1:])


def test_signed_links_are_pymavlinks() -> None:
    key = bytes(range(32))
    data = _encode(FastMAVLink, key)
    assert data == _encode(mav.MAVLink, key)
    assert _fields(_parse(FastMAVLink, data, key=key)) == _fields(_parse(mav.MAVLink, data, key=key))
    # an unsigned frame on a link with a key is refused, as by pymavlink
    p = FastMAVLink(None)
    p.robust_parsing, p.signing.secret_key = True, key
    assert {m.get_type() for m in p.parse_buffer(_encode(FastMAVLink)) or ()} == {"BAD_DATA"}


def test_a_connections_own_dialect_through_speed_up() -> None:
    from pymavlink.dialects.v20 import all as dialect  # what a mavutil connection uses by default

    data = _encode(mav.MAVLink)
    fast = speed_up(dialect.MAVLink(None))
    assert speed_up(fast) is fast and type(fast).__mro__[2] is dialect.MAVLink
    fast.robust_parsing = True
    got = fast.parse_buffer(data) or []
    assert _fields(got) == _fields(_parse(dialect.MAVLink, data)) and type(got[0]).__module__ == dialect.__name__


def test_send_fields_writes_what_pymavlink_sends_for_the_message() -> None:
    # the fast messages without a message object; arrays, strings and signed links through pymavlink's
    for key in (None, bytes(range(32))):
        ref, fast = _Sink(), _Sink()
        m_ref, m_fast = mav.MAVLink(ref, srcSystem=1, srcComponent=1), FastMAVLink(fast, srcSystem=1, srcComponent=1)
        if key is not None:
            for m in (m_ref, m_fast):
                m.signing.secret_key, m.signing.sign_outgoing, m.signing.timestamp = key, True, 1
        for msg in _messages() * 2:  # twice: the sequence numbers wrap the same way
            m_ref.send(msg)
            args = (getattr(msg, f"_{name}_raw", getattr(msg, name)) for name in msg.fieldnames)  # strings: as given
            m_fast.send_fields(type(msg), *args)
        assert bytes(fast.data) == bytes(ref.data)
        assert (m_fast.seq, m_fast.total_packets_sent, m_fast.total_bytes_sent) == (
            m_ref.seq, m_ref.total_packets_sent, m_ref.total_bytes_sent)
