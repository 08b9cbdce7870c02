"""The shared YAML reader (plans/fields.py) every data file goes through: duplicate keys, deep
nesting, characters YAML forbids and wrong container types are one-line errors naming the file
and where; merges and aliases still work."""

from __future__ import annotations

import os
import stat
import sys

import pytest

from plans.fields import (
    FILE_KINDS,
    MAX_FILE_BYTES,
    MAX_NESTING,
    Bounds,
    DataFileError,
    FieldReader,
    OutputError,
    current_umask,
    load_yaml,
    one_line,
    output_dir,
    parse_yaml,
    read_bounded,
    write_atomic,
    write_atomic_bytes,
)
from runtime.cli import exit_status


class SomeError(DataFileError):
    pass


def fails(text: str, match: str) -> str:
    with pytest.raises(SomeError, match=match) as e:
        parse_yaml(text, "f.yaml", SomeError)
    message = str(e.value)
    assert message.startswith("f.yaml: ") and "\n" not in message
    return message


@pytest.mark.parametrize(
    "text,match",
    [
        ("a: 1\na: 2\n", r"f.yaml: a: key given on lines 1 and 2; expected each key once"),
        ("{a: 1, a: 1}", r"f.yaml: a: key given twice on line 1"),
        ("x:\n  - {b: 1}\n  - {b: 1, c: 2, b: 3}\n", r"x\[1\].b: key given twice on line 3"),
        ("1: a\n1.0: b\n", r"1.0: key given"),  # equal keys after construction
        ("yes: a\ntrue: b\n", r"True: key given"),
        ("'a': 1\n\"a\": 2\n", r"a: key given on lines 1 and 2"),
        ("a:\n  b:\n    c: 1\n    c: 2\n", r"a.b.c: key given on lines 3 and 4"),
    ],
)
def test_a_key_given_twice_is_refused_with_its_key_path(text, match):
    fails(text, match)


def test_merge_keys_may_be_overridden_and_aliases_are_shared():
    data = parse_yaml("base: &b {a: 1, b: 2}\nm: {<<: *b, a: 3}\nn: *b\n", "f.yaml")
    assert data["m"] == {"a": 3, "b": 2} and data["n"] is data["base"]


def test_aliases_nested_many_times_are_checked_once_each():
    # 40 levels, each referring to the one below twice: 2^40 paths, 40 nodes
    lines = ["l0: &l0 [1]"] + [f"l{i}: &l{i} [*l{i - 1}, *l{i - 1}]" for i in range(1, 41)]
    data = parse_yaml("\n".join(lines) + "\n", "f.yaml")
    assert data["l40"][0] is data["l39"]


@pytest.mark.parametrize(
    "text",
    [
        "[" * 3000 + "]" * 3000,
        "{a: " * 3000 + "1" + "}" * 3000,
        "- " * 3000 + "x",
        "".join(f"{' ' * i}k:\n" for i in range(200)) + " " * 200 + "v\n",
    ],
    ids=["flow-list", "flow-mapping", "block-list", "block-mapping"],
)
def test_deep_nesting_is_one_line_not_a_recursion_error(text):
    fails(text, rf"line \d+ column \d+: nested more than {MAX_NESTING} levels deep")


def test_nesting_up_to_the_limit_is_read():
    depth = MAX_NESTING
    data = parse_yaml("[" * depth + "]" * depth, "f.yaml")
    for _ in range(depth - 1):
        data = data[0]
    assert data == []


def test_a_deep_caller_stack_gives_the_value_or_one_line_never_a_recursion_error():
    # libyaml's composer does not recurse in Python; PyYAML's own does, and is caught
    limit = sys.getrecursionlimit()

    def deep(n):
        return deep(n - 1) if n else parse_yaml("[" * 60 + "]" * 60, "f.yaml", SomeError)

    sys.setrecursionlimit(400)
    try:
        data = deep(250)
    except SomeError as e:
        assert str(e) == "f.yaml: nested too deep for the YAML parser"
    else:
        for _ in range(59):
            data = data[0]
        assert data == []
    finally:
        sys.setrecursionlimit(limit)


@pytest.mark.parametrize(
    "text,match",
    [
        ("a: b\x00c\n", r"f.yaml: line 1 column 5: character U\+0000 is not allowed"),
        ("a: 1\n# \x00\n", r"line 2 column 3: character U\+0000"),
        ("a: \x1b[31m\n", r"line 1 column 4: character U\+001B"),
        ("\x00", r"line 1 column 1: character U\+0000"),
    ],
)
def test_characters_yaml_forbids_are_one_line_with_line_and_column(text, match):
    fails(text, match)


def test_a_nul_byte_in_a_file_is_one_line(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_bytes(b"format: x\nname: a\x00b\n")
    with pytest.raises(DataFileError, match=r"x.yaml: line 2 column 8: character U\+0000") as e:
        load_yaml(p)
    assert "\n" not in str(e.value)


def test_syntax_errors_stay_one_line():
    fails("a: [1, 2\n", r"not valid YAML")
    fails("a: 1\n---\nb: 2\n", r"found another document")
    fails("a: !!python/object/apply:os.system [ls]\n", r"could not determine a constructor")


@pytest.mark.parametrize(
    "value,kind", [([], "a list"), (False, "a boolean"), (0, "an integer"), ("", "a string")]
)
def test_a_wrong_container_is_not_an_empty_mapping(value, kind):
    r = FieldReader("f.yaml", SomeError)
    with pytest.raises(SomeError, match=rf"f.yaml: defaults: expected a mapping .*got {kind}"):
        r.section(value, "defaults", optional=["a"])
    with pytest.raises(SomeError, match=rf"got {kind}"):
        r.mapping(value, "defaults", required=[])


def test_an_absent_or_bare_section_is_empty():
    r = FieldReader("f.yaml", SomeError)
    assert r.section(None, "defaults", optional=["a"]) == {}
    assert r.section({"a": 1}, "defaults", optional=["a"]) == {"a": 1}
    assert parse_yaml("defaults:\n", "f.yaml") == {"defaults": None}


def test_messages_escape_newlines_and_control_characters():
    r = FieldReader("f.yaml", SomeError)
    with pytest.raises(SomeError) as e:
        r.mapping({"bad\nkey\x00": 1}, "top", required=[])
    assert str(e.value) == "f.yaml: top.bad\\nkey\\x00: unknown key (allowed: )"
    assert one_line("a\r\nb\tc\x7f") == "a\\r\\nb\tc\\x7f"


# --- writing files -------------------------------------------------------------------------


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield
    os.umask(old)


def test_new_files_get_the_users_umask_not_0600(tmp_path, umask_027):
    assert current_umask() == 0o027
    write_atomic(tmp_path / "plan.yaml", "a: 1\n")
    write_atomic_bytes(tmp_path / "pic.png", b"\x89PNG")
    for name in ("plan.yaml", "pic.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640


def test_a_replaced_file_keeps_its_mode_and_no_temporary_is_left(tmp_path):
    target = tmp_path / "plan.yaml"
    target.write_text("old")
    target.chmod(0o604)
    write_atomic(target, "new")
    assert target.read_text() == "new" and stat.S_IMODE(target.stat().st_mode) == 0o604
    assert [p.name for p in tmp_path.iterdir()] == ["plan.yaml"]


def test_a_path_through_a_file_is_one_line_naming_the_file_in_the_way(tmp_path):
    blocker = tmp_path / "FILE"
    blocker.write_text("x")
    with pytest.raises(OutputError) as err:
        write_atomic(blocker / "x.yaml", "a: 1")
    assert (
        str(err.value) == f"{blocker / 'x.yaml'}: cannot write ({blocker} is a file, not a folder)"
    )
    assert exit_status(err.value) == 2


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_one_line_and_leaves_nothing(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="cannot write .*Permission denied"):
            write_atomic(ro / "x.yaml", "a: 1")
        with pytest.raises(OutputError, match="cannot write into the runs folder"):
            output_dir(ro, "runs folder")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_output_dir_refuses_a_file_and_makes_a_missing_folder(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="is a file, expected a folder"):
        output_dir(tmp_path / "f", "runs folder")
    assert output_dir(tmp_path / "a" / "b").is_dir()


# --- the wrong kind of file ----------------------------------------------------------------


@pytest.mark.parametrize("got", sorted(FILE_KINDS))
def test_every_other_known_format_is_named_with_what_takes_it(got):
    expected = "micad-scene/1" if got != "micad-scene/1" else "micad-plan/1"
    r = FieldReader("f.yaml", SomeError)
    with pytest.raises(SomeError) as err:
        r.expect_format({"format": got, "anything": 1}, expected)
    kind, use = FILE_KINDS[got]
    message = str(err.value)
    assert message.startswith(f"f.yaml: format: this is a {kind} file ({got}), not a ")
    assert message.endswith(use.format(file="f.yaml")) and "\n" not in message


@pytest.mark.parametrize(
    "data", [{"format": "micad-scene/1"}, {"format": "other/9"}, {}, [1], None]
)
def test_the_right_format_or_an_unknown_one_is_left_to_the_reader(data):
    FieldReader("f.yaml", SomeError).expect_format(data, "micad-scene/1")


@pytest.mark.parametrize(
    "text,match",
    [
        (
            "when: 2025-02-30\n",
            r"line 1 column 7: '2025-02-30' is not a date .*day is out of range",
        ),
        ("x: !!float abc\n", r"line 1 column 4: 'abc' is not a number$"),
        (
            "x: " + "7" * 5000 + "\n",
            r"line 1 column 4: '7{20}'\.\.\. \(5000 characters\) is not an integer",
        ),
        ("x: !!timestamp x\n", r"line 1 column 4: 'x' is not a date"),
        ("x: [1, !!bool maybe]\n", r"line 1 column 8: 'maybe' is not true or false"),
        ("2025-13-01: a\n", r"line 1 column 1: '2025-13-01' is not a date"),
    ],
)
def test_a_scalar_its_tag_cannot_construct_is_named_by_line_and_column(text, match):
    fails(text, match)


def test_a_number_out_of_its_bounds_names_the_range_and_the_unit():
    r = FieldReader("f.yaml", SomeError)
    speed = Bounds(0.01, 1.0, "m/s", "a Scout's wheel speed limit")
    assert r.number(0.3, "limits.speed_mps", bounds=speed) == 0.3
    with pytest.raises(SomeError) as e:
        r.number(1e-300, "limits.speed_mps", bounds=speed)
    assert str(e.value) == (
        "f.yaml: limits.speed_mps: expected 0.01 to 1 m/s (a Scout's wheel speed limit), "
        "got 1e-300 m/s"
    )
    with pytest.raises(
        SomeError, match=r"x: expected a finite number, got an integer of about 4000"
    ):
        r.number(10**3999, "x")
    with pytest.raises(
        SomeError, match=r"n: expected an integer from 0 to 10 frames, got an integer"
    ):
        r.integer(10**30, "n", bounds=Bounds(0, 10, "frames"))
    with pytest.raises(
        SomeError, match=r"got a string '1e-3' \(YAML reads it as text: write 1.0e-3\)"
    ):
        r.number("1e-3", "x")


def test_read_bounded_reads_regular_files_up_to_their_kinds_cap(tmp_path, monkeypatch):
    p = tmp_path / "f.yaml"
    p.write_bytes(b"a: 1\n" * 10)
    assert read_bounded(p, "fleet", SomeError) == b"a: 1\n" * 10
    assert read_bounded(p, "fleet", SomeError, head=4) == b"a: 1"
    monkeypatch.setitem(MAX_FILE_BYTES, "fleet", 49)
    with pytest.raises(SomeError, match=r"f.yaml: 50 bytes, larger than a fleet file may be \(49"):
        read_bounded(p, "fleet", SomeError)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)  # nobody writes: opening it for reading would block
    with pytest.raises(
        SomeError, match=r"pipe: is a FIFO \(named pipe\), expected a regular fleet"
    ):
        read_bounded(fifo, "fleet", SomeError)
    with pytest.raises(
        SomeError, match=r"f.yaml/x: no such file \(.*f.yaml is a file, not a folder\)"
    ):
        read_bounded(p / "x", "fleet", SomeError)
