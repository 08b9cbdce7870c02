"""The Ndirect codec: golden bytes from the fact sheet and round trips of every packet."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.scout.errors import CommandRangeError, ProtocolError
from drivers.scout.protocol import (
    COMMANDS,
    GET_BP,
    GET_RA,
    GET_RC,
    GET_RV,
    GET_SN,
    NAK,
    STATE_REPLY_TYPES,
    BumperReply,
    Command,
    ConfigurationReply,
    Nak,
    RaReply,
    SonarReply,
    StatePacket,
    VelocityReply,
    command,
    decode_command,
    decode_reply,
    decode_s16,
    encode_s16,
    expected_reply_type,
    frame_bytes,
    parse_frame,
)
from drivers.scout.state import ScoutState
from runtime.cli import exit_status

GOLDEN_GS_REPLY = bytes.fromhex(
    "01 2C 00 07"
    " 14 17 1A 1D 20 23 26 29 2C 2F 32 35 38 3B 3E 41"
    " 04 01 00"
    " 00 00 00 00 00 00 00 00"
    " 00 00 00 00 00 00"
    " 00 00"
    " 00"
    " 40 E2 01 00"
    " E6 E6"
    " D0 5C"
)


def test_vm_100_minus50_0_is_the_worked_example_bytes():
    assert command("vm", 100, -50, 0).encode() == bytes.fromhex(
        "01 08 00 05 64 00 32 80 00 00 24 5C"
    )


def test_gs_is_the_worked_example_bytes():
    assert command("gs").encode() == bytes.fromhex("01 02 00 07 0A 5C")


def test_conf_tm_5_is_the_bytes_seen_on_the_wire():
    assert command("conf_tm", 5).encode() == bytes.fromhex("01 03 00 12 05 1B 5C")


def test_golden_gs_reply_decodes_to_the_example_values():
    reply = decode_reply(parse_frame(GOLDEN_GS_REPLY))
    assert isinstance(reply, StatePacket)
    assert reply.type == 7
    assert reply.sonar_in == tuple(range(20, 66, 3))
    assert reply.bumpers == 0x000104
    assert (reply.x, reply.y, reply.steer, reply.vtrans, reply.vsteer) == (0, 0, 0, 0, 0)
    assert reply.time_ms == 123456
    assert (reply.cpu_raw, reply.motor_raw) == (230, 230)


def test_golden_gs_reply_is_what_the_encoder_produces_for_those_values():
    packet = StatePacket(
        type=7,
        sonar_in=tuple(range(20, 66, 3)),
        bumpers=0x104,
        time_ms=123456,
        cpu_raw=230,
        motor_raw=230,
    )
    assert packet.encode() == GOLDEN_GS_REPLY


def test_raw_voltage_230_reads_11_29_v_cpu_and_12_09_v_motor():
    st_ = ScoutState.from_packet(decode_reply(parse_frame(GOLDEN_GS_REPLY)))
    assert st_.cpu_v == pytest.approx(11.29, abs=0.005)
    assert st_.battery_v == pytest.approx(12.09, abs=0.005)
    assert st_.robot_time_s == pytest.approx(123.456)
    assert st_.sonar_m[0] == pytest.approx(20 * 0.0254)


def test_sign_magnitude_decoding_of_the_fact_sheet_cases():
    assert decode_s16(0x40, 0x9C) == -7232  # what Ndirect makes of 40000
    assert decode_s16(0x00, 0x80) == 0  # negative zero
    assert decode_s16(0x32, 0x80) == -50
    assert encode_s16(-50) == bytes((0x32, 0x80))
    assert encode_s16(32767) == bytes((0xFF, 0x7F))


def test_values_ndirect_would_garble_are_refused_before_sending():
    with pytest.raises(CommandRangeError, match="40000"):
        command("pr", 40000, 0, 0).encode()
    with pytest.raises(CommandRangeError, match="1000"):
        command("conf_tm", 1000).encode()
    with pytest.raises(CommandRangeError):
        command("vm", 1, 2)  # wrong argument count
    with pytest.raises(CommandRangeError):
        command("pa", 1, 2, 3)  # not a Scout command


def test_unsigned_fields_send_the_absolute_value_like_ndirect():
    assert command("ac", 300, -300, 0).encode() == command("ac", 300, 300, 0).encode()
    assert decode_command(parse_frame(command("ac", 300, -300, 0).encode())).args == (300, 300, 0)


def test_ws_axis_flags_are_capped_at_one():
    assert decode_command(parse_frame(command("ws", 5, 1, 0, 10).encode())).args == (1, 1, 0, 10)


def test_nak_is_type_8_with_an_empty_body():
    assert Nak().encode() == bytes.fromhex("01 02 00 08 0B 5C")
    assert isinstance(decode_reply(parse_frame(Nak().encode())), Nak)


_KIND = {"s16": st.integers(-32767, 32767), "u16": st.integers(0, 65535), "u8": st.integers(0, 255)}


@st.composite
def any_command(draw):
    spec = draw(st.sampled_from(sorted(COMMANDS.values(), key=lambda s: s.name)))
    args = []
    for i, (_, kind) in enumerate(spec.fields):
        if spec.name == "ws" and i < 3:
            args.append(draw(st.integers(0, 1)))
        else:
            args.append(draw(_KIND[kind]))
    return Command(spec.name, tuple(args))


@settings(max_examples=300, deadline=None)
@given(any_command())
def test_every_command_round_trips_through_its_bytes(cmd):
    data = cmd.encode()
    frame = parse_frame(data)
    assert frame.n == len(data) - 4
    assert decode_command(frame) == cmd


def test_every_scout_command_has_a_spec_and_the_documented_length():
    expected_n = {
        "ac": 8,
        "sp": 8,
        "pr": 8,
        "vm": 8,
        "mv": 14,
        "gs": 2,
        "st": 2,
        "lp": 2,
        "dp": 6,
        "da": 6,
        "zr": 2,
        "ws": 6,
        "conf_tm": 3,
        "conf_sn": 19,
        "conf_ser": 5,
        "get_sn": 2,
        "get_rc": 2,
        "get_rv": 2,
        "get_bp": 2,
        "get_ra": 2,
    }
    assert set(COMMANDS) == set(expected_n)
    for name, n in expected_n.items():
        assert COMMANDS[name].payload_size + 2 == n, name


def test_expected_reply_types_follow_the_decoding_table():
    assert expected_reply_type(command("get_sn")) == GET_SN
    assert expected_reply_type(command("get_rc")) == GET_RC
    assert expected_reply_type(command("get_rv")) == GET_RV
    assert expected_reply_type(command("get_bp")) == GET_BP
    assert expected_reply_type(command("get_ra")) == GET_RA
    for name, spec in COMMANDS.items():
        if spec.reply == "state":
            assert spec.type in STATE_REPLY_TYPES, name
            assert expected_reply_type(command(name, *([0] * len(spec.fields)))) == spec.type


s16 = st.integers(-32767, 32767)
u8 = st.integers(0, 255)
sonar = st.tuples(*([u8] * 16))
time_ms = st.integers(0, 2**32 - 1)

any_reply = st.one_of(
    st.builds(
        StatePacket,
        type=st.sampled_from(sorted(STATE_REPLY_TYPES)),
        sonar_in=sonar,
        bumpers=st.integers(0, 2**24 - 1),
        x=s16,
        y=s16,
        steer=s16,
        turret=s16,
        vtrans=s16,
        vsteer=s16,
        vturret=s16,
        compass=s16,
        motor=u8,
        time_ms=time_ms,
        cpu_raw=u8,
        motor_raw=u8,
    ),
    st.builds(SonarReply, sonar_in=sonar, time_ms=time_ms),
    st.builds(ConfigurationReply, s16, s16, s16, s16),
    st.builds(VelocityReply, s16, s16, s16),
    st.builds(BumperReply, bumpers=st.integers(0, 2**24 - 1), time_ms=time_ms),
    st.builds(RaReply, body=st.binary(max_size=20)),
    st.just(Nak()),
)


@settings(max_examples=300, deadline=None)
@given(any_reply)
def test_every_reply_round_trips_through_its_bytes(reply):
    assert decode_reply(parse_frame(reply.encode())) == reply


def test_reply_lengths_match_the_fact_sheet():
    assert len(StatePacket().encode()) == 48
    assert parse_frame(SonarReply((0,) * 16).encode()).n == 22
    assert parse_frame(ConfigurationReply(0, 0, 0, 0).encode()).n == 10
    assert parse_frame(VelocityReply(0, 0, 0).encode()).n == 8
    assert parse_frame(BumperReply(0).encode()).n == 9


def test_a_short_state_packet_is_a_protocol_error_naming_the_length_byte():
    with pytest.raises(ProtocolError, match="N = 44") as info:
        decode_reply(parse_frame(frame_bytes(7, b"\x00" * 10)))
    assert info.value.offset == 1
    assert exit_status(info.value) == 2


def test_n200_only_and_unknown_reply_types_are_protocol_errors():
    with pytest.raises(ProtocolError, match="infrared"):
        decode_reply(parse_frame(frame_bytes(19, b"\x00" * 12)))
    with pytest.raises(ProtocolError, match="type 99"):
        decode_reply(parse_frame(frame_bytes(99)))


def test_a_command_frame_of_the_wrong_size_or_type_is_refused_by_the_robot_decoder():
    with pytest.raises(ProtocolError, match="vm needs N = 8"):
        decode_command(parse_frame(frame_bytes(5, b"\x00\x00")))
    with pytest.raises(ProtocolError, match="type 6"):
        decode_command(parse_frame(frame_bytes(6, b"\x00" * 7)))  # ct(): not on a Scout
    assert NAK == 8
