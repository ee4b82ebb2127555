"""The ``navstack collect`` arguments."""

from __future__ import annotations

import argparse

import pytest

import sims.collect_cli as collect_cli
from sims.collect_cli import add_collect_arguments


def test_cli_arguments_have_defaults_and_exclude_overwrite_with_resume():
    parser = argparse.ArgumentParser(prog="navstack collect")
    add_collect_arguments(parser)
    args = parser.parse_args(["--out", "d"])
    assert (args.split, args.examples, args.seed, args.resolution) == ("train", 200_000, 0, 0.05)
    assert args.handler is collect_cli.run_collect
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "d", "--overwrite", "--resume"])
