"""The ``navstack collect`` arguments."""

from __future__ import annotations

import argparse

import pytest

import sims.collect_cli as collect_cli
from sims.collect_cli import add_collect_arguments
from sims.worlds import split_worlds


def test_cli_arguments_have_defaults_and_exclude_overwrite_with_resume():
    parser = argparse.ArgumentParser(prog="navstack collect")
    add_collect_arguments(parser)
    args = parser.parse_args(["--out", "d"])
    assert (args.split, args.examples, args.seed, args.resolution) == ("train", 200_000, 0, 0.05)
    assert args.handler is collect_cli.run_collect
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "d", "--overwrite", "--resume"])


def test_worlds_per_category_collects_the_first_k_seeds_of_every_category(monkeypatch):
    calls = []

    class Stop(Exception):
        pass

    def fake_collect(split, out, examples, **kwargs):
        calls.append((split, kwargs["worlds"]))
        raise Stop

    import sims.collection

    monkeypatch.setattr(sims.collection, "collect", fake_collect)
    parser = argparse.ArgumentParser(prog="navstack collect")
    add_collect_arguments(parser)
    for argv, worlds in (
        (["--out", "d"], None),
        (["--out", "d", "--worlds-per-category", "12"], split_worlds("train", 12)),
        (["--out", "d", "--split", "val", "--worlds-per-category", "3"], split_worlds("val", 3)),
    ):
        with pytest.raises(Stop):
            collect_cli.run_collect(parser.parse_args(argv))
        assert calls[-1][1] == worlds
    assert len(calls[1][1]) == 60


def test_building_the_command_line_loads_no_simulator() -> None:
    import subprocess
    import sys

    probe = (
        "import sys, contextlib, io\n"
        "from navstack import cli\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    cli.main(['collect', '--help'])\n"
        "print(sorted(m for m in ('torch', 'pymunk', 'sims.physics') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
