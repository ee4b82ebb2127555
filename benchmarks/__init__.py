"""navstack's speed benchmarks: one script per figure, and ``python -m benchmarks`` for all.

Each ``bench_*.py`` runs on its own (``python benchmarks/bench_planner.py``) and has a
``suite(repeats=K, quick=...)`` that :mod:`benchmarks.suite` calls to put its figures, each
beside its baseline measured in the same run, into one table and ``benchmarks/results.md``.
"""
