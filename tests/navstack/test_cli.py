"""The ``navstack`` command's world and tree subcommands, in-process."""

from __future__ import annotations

from pathlib import Path

import pytest

from navstack import cli
from navstack.mapio import load_map

FILES = ("world.json", "occupancy.yaml", "occupancy.pgm", "collision.yaml", "collision.pgm")


@pytest.fixture(scope="module")
def two_worlds(tmp_path_factory) -> tuple[Path, Path]:
    a = tmp_path_factory.mktemp("a")
    b = tmp_path_factory.mktemp("b")
    for out in (a, b):
        assert cli.main(["world", "--category", "bathroom", "--seed", "1", "--out", str(out)]) == 0
    return a, b


def test_world_writes_the_world_its_maps_and_a_picture(two_worlds) -> None:
    a, _ = two_worlds
    for name in (*FILES, "world.png"):
        assert (a / name).stat().st_size > 0, name
    assert (a / "world.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    occ = load_map(a / "occupancy.yaml")
    gt = load_map(a / "collision.yaml")
    assert occ.info == gt.info
    assert occ.occupied.any() and occ.unknown.any() and occ.free.any()


def test_the_same_category_and_seed_give_byte_identical_files(two_worlds) -> None:
    a, b = two_worlds
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_world_reports_what_the_laser_missed(two_worlds, capsys) -> None:
    out = two_worlds[0]
    cli.main(["world", "--category", "bathroom", "--seed", "1", "--out", str(out)])
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("bathroom_1:") and "collision cells" in line and "%" in line


def test_an_unknown_category_is_refused_by_the_parser(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        cli.main(["world", "--category", "garage"])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_tree_prints_every_behaviour(capsys) -> None:
    assert cli.main(["tree"]) == 0
    text = capsys.readouterr().out
    for name in (
        "BumpReaction",
        "BackUp",
        "Replan",
        "ComputePath",
        "FollowPath",
        "Recovery",
        "Spin",
        "Wait",
        "StillNavigating",
    ):
        assert name in text
