"""The benchmark suite: ``python -m benchmarks [--quick] [--json FILE] [--only NAME ...]``.

Each module measures one cost side by side with its baseline in the same run and returns
:class:`benchmarks.report.BenchResult` objects; :mod:`benchmarks.run` prints them as a table and
writes one JSON document (schema: :data:`benchmarks.schema.SCHEMA`). Benchmarks report figures
and never assert on timings.
"""
