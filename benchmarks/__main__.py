"""``python -m benchmarks``: every benchmark, one table, ``benchmarks/results.md``."""

from benchmarks.suite import main

raise SystemExit(main())
