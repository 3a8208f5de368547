"""The benchmark suite still runs, prints every figure and writes a valid JSON document.

Structure only: these tests never look at a timing value.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from benchmarks.report import Figure, Ratio, distribution, ratio
from benchmarks.schema import SCHEMA, validate

REPO = Path(__file__).resolve().parents[2]

# Every group of the suite and the figures the issue asks for, by benchmark name.
EXPECTED_BENCHMARKS = {
    "scheduler_lateness_default",
    "scheduler_lateness_realtime",
    "tcu_cycle",
    "codec",
    "plant",
    "cosim_lockstep",
    "rt_latency_default",
    "rt_latency_realtime",
    "sweep",
}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], str]:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--quick", "--json", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text(encoding="utf-8")), done.stdout


@pytest.mark.bench
def test_quick_run_writes_a_document_that_matches_the_schema(
    quick_run: tuple[dict[str, Any], str],
) -> None:
    document, _ = quick_run
    assert validate(document) == []
    assert document["quick"] is True
    assert document["machine"]["cores"] >= 1
    assert {"numpy", "numba", "python-can", "cantools"} <= set(document["machine"]["versions"])


@pytest.mark.bench
def test_quick_run_has_every_benchmark_with_ours_and_a_baseline(
    quick_run: tuple[dict[str, Any], str],
) -> None:
    document, stdout = quick_run
    by_name = {b["name"]: b for b in document["benchmarks"]}
    assert set(by_name) >= EXPECTED_BENCHMARKS
    for name in EXPECTED_BENCHMARKS:
        bench = by_name[name]
        roles = {f["role"] for f in bench["figures"]}
        assert "ours" in roles, name
        assert roles & {"baseline", "reference"}, name
        assert bench["baseline"], name
        assert bench["title"] in stdout, name  # the table prints it
        assert all(f["value"] is not None for f in bench["figures"] if f["role"] == "ours"), name


@pytest.mark.bench
def test_distributions_carry_median_p99_and_max(quick_run: tuple[dict[str, Any], str]) -> None:
    document, _ = quick_run
    by_name = {b["name"]: b for b in document["benchmarks"]}
    for name in ("scheduler_lateness_default", "tcu_cycle", "rt_latency_default"):
        first = by_name[name]["figures"][0]
        assert first["role"] == "ours"
        assert None not in (first["median"], first["p99"], first["max"]), name
        assert first["n"] > 0


@pytest.mark.bench
def test_same_run_ratios_are_reported(quick_run: tuple[dict[str, Any], str]) -> None:
    document, _ = quick_run
    by_name = {b["name"]: b for b in document["benchmarks"]}
    for name in ("scheduler_lateness_default", "codec", "plant", "cosim_lockstep", "sweep"):
        assert by_name[name]["ratios"], name
        assert any(r["value"] is not None for r in by_name[name]["ratios"]), name


def test_validator_rejects_what_the_schema_forbids() -> None:
    good = {
        "schema_version": 1,
        "generated_utc": "2026-01-01T00:00:00Z",
        "command": "python -m benchmarks",
        "quick": True,
        "wall_s": 1.0,
        "machine": {
            "cores": 2,
            "load_average": [0.5, 0.4, 0.3],
            "usable_cores": 2,
            "cpu_model": "x",
            "python": "3.11.7",
            "implementation": "cpython",
            "platform": "Linux",
            "versions": {"numpy": "2"},
        },
        "benchmarks": [],
    }
    assert validate(good) == []
    assert validate({**good, "quick": "yes"}) == ["$.quick: expected boolean, got str"]
    assert validate({**good, "extra": 1}) == ["$: unexpected key 'extra'"]
    missing = dict(good)
    del missing["machine"]
    assert validate(missing) == ["$: missing key 'machine'"]
    bad_figure = {"label": "x", "role": "mine", "unit": "us", "value": True}
    figure_schema = SCHEMA["properties"]["benchmarks"]["items"]["properties"]["figures"]["items"]
    errors = validate(bad_figure, figure_schema)
    assert any("role" in e for e in errors)
    assert any("value" in e for e in errors)
    assert any("missing key 'median'" in e for e in errors)


def test_distribution_and_ratio_helpers() -> None:
    figure = distribution("x", "ours", [float(v) for v in range(1, 101)])
    assert isinstance(figure, Figure)
    assert (figure.median, figure.p99, figure.maximum, figure.n) == (50.5, 99.0, 100.0, 100)
    assert distribution("empty", "ours", []).value is None
    assert ratio("r", 1.0, 0.0, "m") == Ratio("r", None, "m")
    assert ratio("r", 3.0, 2.0, "m").value == 1.5
    with pytest.raises(ValueError, match="role"):
        Figure("x", "mine", "us", 1.0)


@pytest.mark.bench
def test_real_time_settings_are_reported_for_both_configurations(
    quick_run: tuple[dict[str, Any], str],
) -> None:
    document, _ = quick_run
    by_name = {b["name"]: b for b in document["benchmarks"]}
    for name in ("scheduler_lateness_default", "scheduler_lateness_realtime"):
        assert by_name[name]["settings"]["real-time settings"], name
    for name in ("rt_latency_default", "rt_latency_realtime"):
        assert by_name[name]["settings"]["TCU thread real-time settings"], name
    default = by_name["scheduler_lateness_default"]["settings"]["real-time settings"]
    assert default.startswith("default scheduler")
