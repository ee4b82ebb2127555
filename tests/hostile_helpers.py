"""What the hostile tests share: hypothesis settings, mutated files, a memory bound."""

from __future__ import annotations

import resource
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

HOSTILE = settings(
    max_examples=80,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

#: Fragments a hostile user splices into a file.
FRAGMENTS = [
    b".nan",
    b".inf",
    b"-.inf",
    b"1e308",
    b"-1",
    b"0",
    b"-0.3",
    b"1e-5",
    b"100000",
    b"&a [1, 2, 3]",
    b"*a",
    b"<<: *a",
    b"[[[[[[[[[[",
    b"]]]]",
    b"{",
    b"}",
    b": ",
    b"\n",
    b"  ",
    b"- ",
    b"? ",
    b"\xff\xfe",
    b"\x00",
    b"\xc3(",
    b"!!python/object:os.system {}",
    b"!!binary xyz",
    b"9" * 50,
    b"2001-13-45",
    b"'",
    b'"',
    b"#",
    b"---\n",
    b"...\n",
    b"%YAML 1.1\n",
]


@st.composite
def mutated(draw, base: bytes) -> bytes:
    """``base`` with a few random edits: fragments inserted, bytes flipped, ranges deleted,
    the tail cut."""
    data = bytearray(base)
    for _ in range(draw(st.integers(0, 6))):
        op = draw(st.sampled_from(["insert", "flip", "delete", "cut"]))
        at = draw(st.integers(0, len(data)))
        if op == "insert":
            data[at:at] = draw(st.sampled_from(FRAGMENTS))
        elif op == "flip" and at < len(data):
            data[at] = draw(st.integers(0, 255))
        elif op == "delete":
            del data[at : at + draw(st.integers(1, 40))]
        elif op == "cut":
            del data[at:]
    return bytes(data)


def hostile_bytes(*bases: bytes):
    return st.one_of(st.binary(max_size=400), *(mutated(b) for b in bases))


class MemoryBound:
    """The process's peak RSS may grow by at most ``mb`` during a block."""

    def __init__(self, mb: float = 400) -> None:
        self.mb = mb

    def __enter__(self):
        self.before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return self

    def __exit__(self, *exc) -> None:
        grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self.before) / 1024
        assert grown < self.mb, f"peak memory grew by {grown:.0f} MB"


def one_line(exc: BaseException, source: Path | str) -> str:
    msg = str(exc)
    assert "\n" not in msg
    assert msg.startswith(str(source)), msg
    assert len(msg) < 600, msg
    return msg


def alias_bomb(levels: int = 9, key: str = "origin") -> str:
    """The billion laughs: 10 ** levels values from a few hundred bytes."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    lines.append(f"{key}: *a{levels - 1}")
    return "\n".join(lines) + "\n"
