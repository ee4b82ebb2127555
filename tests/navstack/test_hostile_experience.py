"""Hostile experience stores: a torn line anywhere loses that line only, with a warning naming
it; the store is only ever appended to; nothing that is not finite is ever written."""

from __future__ import annotations

import json
import math
import warnings

import pytest
from hostile_helpers import HOSTILE, MemoryBound, mutated
from hypothesis import given
from hypothesis import strategies as st

from navstack.errors import NavstackError
from navstack.experience import CollisionExample, ExperienceStore, read_examples
from navstack.limits import MAX_EXPERIENCE_LINE


def example(k: int, label: int = 1) -> CollisionExample:
    return CollisionExample(
        time=float(k), pose=(1.0, 2.0, 0.5), point=(1.3, 2.1 + k), direction=(1.0, 0.0), label=label
    )


def store_with(tmp_path, n: int = 4):
    store = ExperienceStore(tmp_path / "experience.jsonl")
    for k in range(n):
        store.add(example(k, label=k % 2))
    return store.path


def lines_of(path):
    return path.read_bytes().split(b"\n")


def test_a_torn_line_in_the_middle_loses_that_line_only_with_a_warning_naming_it(tmp_path):
    path = store_with(tmp_path)
    lines = lines_of(path)
    lines[1] = lines[1][:20]  # torn by a crash, then more examples appended after it
    path.write_bytes(b"\n".join(lines))
    with pytest.warns(UserWarning, match=r"experience\.jsonl: line 2 skipped: torn|not JSON"):
        got = read_examples(path)
    assert [e.time for e in got] == [0.0, 2.0, 3.0]


@pytest.mark.parametrize(
    ("line", "why"),
    [
        (b"garbage \xff\xfe tail", "not UTF-8"),
        (
            b'{"time": 1, "pose": [0, 0, 0], "point": [1, 1], "direction": [1, 0], "label": 2}',
            "label must be 0 or 1",
        ),
        (b'{"time": 1, "pose": [0, 0, 0], "point": [NaN, 1], "direction": [1, 0]}', "NaN"),
        (b'{"time": 1, "pose": [0, 0, 0], "point": [1e400, 1], "direction": [1, 0]}', "not finite"),
        (b'{"time": 1, "pose": [0, 0], "point": [1, 1], "direction": [1, 0]}', "pose must have 3"),
        (b'{"time": 1, "pose": [0, 0, 0], "point": [1, 1], "direction": [0, 0]}', "direction"),
        (b'{"time": 1, "pose": [0, 0, 0], "point": [1e9, 1], "direction": [1, 0]}', "coordinate"),
        (b'{"time": "x", "pose": [0, 0, 0], "point": [1, 1], "direction": [1, 0]}', "'time'"),
        (
            b'{"time": 1, "pose": [0, 0, 0], "point": [1, 1], "direction": [1, 0], "label": true}',
            "label",
        ),
        (b'{"pose": [0, 0, 0]}', "missing key"),
        (b"[1, 2, 3]", "JSON object"),
        (b"[" * 30_000, "not JSON"),
        (b"x" * (MAX_EXPERIENCE_LINE + 10), f"longer than {MAX_EXPERIENCE_LINE}"),
    ],
    ids=lambda v: str(v)[:30],
)
def test_a_bad_line_anywhere_is_skipped_with_a_warning_saying_why(tmp_path, line, why):
    path = store_with(tmp_path, 2)
    path.write_bytes(path.read_bytes() + line + b"\n" + lines_of(path)[0] + b"\n")
    with pytest.warns(UserWarning) as record:
        got = read_examples(path)
    assert len(got) == 3  # the good lines before and after it
    messages = [str(w.message) for w in record]
    assert any("line 3 skipped" in m and why in m for m in messages), messages


def test_a_garbage_tail_with_no_newline_is_skipped_and_the_store_is_appended_to_not_cut(tmp_path):
    path = store_with(tmp_path, 3)
    path.write_bytes(path.read_bytes() + b'{"time": 3, "po')  # a kill mid-write
    before = path.read_bytes()
    with pytest.warns(UserWarning, match="line 4 skipped: torn"):
        store = ExperienceStore(path)  # a robot reopening its store after the crash
    assert len(store) == 3
    store.add(example(9))
    after = path.read_bytes()
    assert after.startswith(before)  # nothing cut or rewritten
    with pytest.warns(UserWarning, match="line 4 skipped"):
        assert [e.time for e in read_examples(path)] == [0.0, 1.0, 2.0, 9.0]


def test_many_bad_lines_give_ten_warnings_and_a_count(tmp_path):
    path = tmp_path / "e.jsonl"
    path.write_bytes(b"junk\n" * 50)
    with pytest.warns(UserWarning) as record:
        assert read_examples(path) == []
    assert len(record) == 11 and "40 more lines skipped" in str(record[-1].message)


def test_a_missing_store_or_a_folder_is_one_navstack_error(tmp_path):
    with pytest.raises(NavstackError, match="experience file not found"):
        read_examples(tmp_path / "nope.jsonl")
    with pytest.raises(NavstackError, match="is a folder"):
        read_examples(tmp_path)
    with pytest.raises(NavstackError, match="is a folder"):
        ExperienceStore(tmp_path)


@pytest.mark.parametrize(
    "bad",
    [
        {"point": (math.nan, 1.0)},
        {"pose": (math.inf, 0.0, 0.0)},
        {"time": math.nan},
        {"label": 2},
    ],
    ids=str,
)
def test_an_example_that_is_not_finite_data_is_never_written(tmp_path, bad):
    store = ExperienceStore(tmp_path / "e.jsonl")
    fields = {"time": 0.0, "pose": (0.0, 0.0, 0.0), "point": (1.0, 1.0), "direction": (1.0, 0.0)}
    with pytest.raises(NavstackError, match="refused an example"):
        store.add(CollisionExample(**{**fields, **bad}))
    assert not store.path.exists() and len(store) == 0


def test_every_line_written_is_strict_json(tmp_path):
    path = store_with(tmp_path)

    def refuse(constant: str) -> None:
        pytest.fail(f"{constant} written")

    for line in path.read_text().splitlines():
        json.loads(line, parse_constant=refuse)


@HOSTILE
@given(
    data=st.one_of(
        st.binary(max_size=600),
        mutated(
            b"".join(
                json.dumps(
                    {
                        "time": k,
                        "pose": [0, 0, 0],
                        "point": [1, k],
                        "direction": [1, 0],
                        "label": k % 2,
                    }
                ).encode()
                + b"\n"
                for k in range(4)
            )
        ),
    )
)
def test_any_bytes_as_an_experience_store_give_examples_and_warnings_never_an_error(tmp_path, data):
    path = tmp_path / "e.jsonl"
    path.write_bytes(data)
    with MemoryBound(200), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = read_examples(path)
        store = ExperienceStore(path, load=True)
    assert len(store) == len(got)
    for e in got:
        assert e.problem() is None
    assert path.read_bytes().startswith(data)  # reopening only ever appends (a newline)
