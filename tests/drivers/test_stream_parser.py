"""The incremental frame parser: resynchronises, raises only ProtocolError, never stalls."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.scout.errors import ProtocolError
from drivers.scout.protocol import (
    MAX_FRAME_N,
    START_BYTE,
    FrameParser,
    StatePacket,
    command,
    frame_bytes,
)


def parse_all(chunks, max_calls=100_000):
    """Feed chunks, drain after each; return (frames, errors). Fails if the parser makes no progress."""
    parser = FrameParser()
    frames, errors = [], []
    calls = 0

    def drain(eof):
        nonlocal calls
        while True:
            calls += 1
            assert calls < max_calls, "parser made no progress"
            before = parser.offset
            try:
                f = parser.next_frame(eof=eof)
            except ProtocolError as exc:
                assert parser.offset > before, "an error must consume bytes"
                errors.append(exc)
                continue
            if f is None:
                return
            frames.append(f)
        # unreachable

    for c in chunks:
        parser.feed(c)
        drain(False)
        assert parser.pending <= MAX_FRAME_N + 4 + len(c)
    drain(True)
    assert parser.pending == 0
    return frames, errors


frame_strategy = st.one_of(
    st.builds(
        lambda t, p: frame_bytes(t, p), st.integers(0, 255), st.binary(max_size=MAX_FRAME_N - 2)
    ),
    st.builds(
        lambda x, y: command("vm", x, y, 0).encode(),
        st.integers(-32767, 32767),
        st.integers(-32767, 32767),
    ),
    st.builds(
        lambda s, t: StatePacket(sonar_in=s, time_ms=t).encode(),
        st.tuples(*([st.integers(0, 255)] * 16)),
        st.integers(0, 2**32 - 1),
    ),
)
garbage_without_start = st.binary(max_size=40).map(lambda b: bytes(x for x in b if x != START_BYTE))


def split(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    out, last = [], 0
    for p in points + [len(data)]:
        out.append(data[last:p])
        last = p
    return out


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=600), st.lists(st.integers(0, 600), max_size=8))
def test_arbitrary_bytes_raise_only_protocol_errors_and_always_drain(data, cuts):
    parse_all(split(data, cuts))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(frame_strategy, min_size=1, max_size=8), st.lists(st.integers(0, 2000), max_size=10)
)
def test_concatenated_frames_split_anywhere_are_all_recovered_in_order(frames, cuts):
    data = b"".join(frames)
    got, errors = parse_all(split(data, cuts))
    assert [frame_bytes(f.type, f.payload) for f in got] == frames
    assert errors == []


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(garbage_without_start, frame_strategy), min_size=1, max_size=6),
    garbage_without_start,
)
def test_frames_are_recovered_after_garbage(pairs, tail):
    data = b"".join(g + f for g, f in pairs) + tail
    got, errors = parse_all([data])
    assert [frame_bytes(f.type, f.payload) for f in got] == [f for _, f in pairs]
    assert len(errors) == sum(1 for g, _ in pairs if g) + (1 if tail else 0)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(frame_strategy, min_size=2, max_size=6), st.data())
def test_a_bit_flip_loses_at_most_the_damaged_frame(frames, data):
    victim = data.draw(st.integers(0, len(frames) - 1))
    bit = data.draw(st.integers(0, len(frames[victim]) * 8 - 1))
    damaged = bytearray(frames[victim])
    damaged[bit // 8] ^= 1 << (bit % 8)
    stream = b"".join(frames[:victim]) + bytes(damaged) + b"".join(frames[victim + 1 :])
    got, errors = parse_all([stream])
    got_bytes = [frame_bytes(f.type, f.payload) for f in got]
    others = frames[:victim] + frames[victim + 1 :]
    # every undamaged frame comes through, in order (the damaged one may or may not)
    it = iter(got_bytes)
    assert all(any(g == f for g in it) for f in others)
    assert errors, "a flipped bit must be noticed"


@settings(max_examples=200, deadline=None)
@given(frame_strategy, frame_strategy, st.integers(1, 200))
def test_a_truncated_frame_does_not_hide_the_next_one(first, second, keep):
    cut = first[: max(1, min(keep, len(first) - 1))]
    got, errors = parse_all([cut + second])
    assert frame_bytes(got[-1].type, got[-1].payload) == second
    assert errors


def test_error_offsets_count_bytes_from_the_start_of_the_stream():
    gs = command("gs").encode()
    bad = bytearray(gs)
    bad[4] ^= 0xFF  # checksum
    _, errors = parse_all([gs + b"\x55\x66" + bytes(bad) + gs])
    assert errors[0].offset == len(gs)  # the garbage run
    assert errors[1].offset == len(gs) + 2 + 4  # the bad checksum byte
    assert "checksum" in str(errors[1])


def test_a_length_claiming_more_than_a_scout_frame_resyncs_at_once():
    gs = command("gs").encode()
    frames, errors = parse_all([b"\x01\xff\x00" + gs])
    assert [frame_bytes(f.type, f.payload) for f in frames] == [gs]
    assert "length N = 255" in str(errors[0])
