"""Resumable sweeps: results kept as they arrive, nothing recomputed on a rerun; the same
points on a Dask cluster give the same results as local processes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from plant_sim.params import load_params, params_to_dict
from studies import experiments as ex
from studies.cluster import ClusterError, run_on_dask
from studies.sweep_store import ResultStore, StoreError

FORCES_N = (150.0, 200.0, 250.0, 300.0)


def _specs(keep_trace: bool = False) -> list[ex.PointSpec]:
    base = params_to_dict(load_params())
    return [
        ex.PointSpec(base, shift_force_n=f, label=f"{f:g} N", keep_trace=keep_trace)
        for f in FORCES_N
    ]


def _same(a: dict, b: dict) -> bool:
    """Equal metrics, NaN (not engaged) equal to NaN."""

    def eq(x: object, y: object) -> bool:
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x):
            return math.isnan(y)
        return x == y

    return a.keys() == b.keys() and all(eq(a[k], b[k]) for k in a)


class _Interrupt(Exception):
    pass


def test_an_interrupted_sweep_resumes_without_recomputing(tmp_path: Path, monkeypatch) -> None:
    specs = _specs()
    reference = ex.map_points(specs, workers=1)
    path = tmp_path / "results.jsonl"
    done = []

    def stop_after_two(n: int) -> None:
        done.append(n)
        if len(done) == 2:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        ex.map_points(specs, workers=1, progress=stop_after_two, store=ResultStore(path))
    assert len(ResultStore(path)) == 2

    ran = []
    real = ex.run_point
    monkeypatch.setattr(ex, "run_point", lambda spec: ran.append(spec) or real(spec))
    resumed = ex.map_points(specs, workers=1, store=ResultStore(path))
    assert [s.shift_force_n for s in ran] == list(FORCES_N[2:])  # only the missing points
    for r, ref in zip(resumed, reference, strict=True):
        assert _same(r.metrics, ref.metrics), (r.metrics, ref.metrics)
    ran.clear()
    ex.map_points(specs, workers=1, store=ResultStore(path))
    assert ran == []  # complete: nothing runs again


def test_a_process_pool_sweep_keeps_what_finished_before_the_interrupt(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"

    def stop(n: int) -> None:
        raise _Interrupt

    with pytest.raises(_Interrupt):
        ex.map_points(_specs(), workers=2, progress=stop, store=ResultStore(path))
    kept = len(ResultStore(path))
    assert 1 <= kept < len(FORCES_N)
    out = ex.map_points(_specs(), workers=2, store=ResultStore(path))
    assert [r.spec.shift_force_n for r in out] == list(FORCES_N)  # order preserved
    assert len(ResultStore(path)) == len(FORCES_N)


def test_a_half_written_last_line_runs_again_and_a_damaged_line_is_named(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    specs = _specs()[:2]
    ex.map_points(specs, workers=1, store=ResultStore(path))
    complete = path.read_text()
    path.write_text(complete + '{"format": 1, "key": "0dda3a1')  # a crash mid-write
    store = ResultStore(path)
    assert len(store) == 2 and store.partial_line_at == len(complete.encode())
    ex.map_points(_specs()[:3], workers=1, store=store)
    assert len(ResultStore(path)) == 3
    assert path.read_text().count("\n") == 3  # the partial line was cut, not kept

    path.write_text("not json\n" + complete)
    with pytest.raises(StoreError, match=r"results\.jsonl:1: damaged results line"):
        ResultStore(path)


def test_the_key_follows_the_physics_not_the_label() -> None:
    a, b = _specs()[:2]
    assert a.key() != b.key()
    relabelled = ex.PointSpec(a.params, shift_force_n=a.shift_force_n, label="other")
    assert relabelled.key() == a.key()
    stiffer = ex.PointSpec(
        a.params,
        shift_force_n=a.shift_force_n,
        overrides=(("spring.spring_stiffness_nm_rad", 60.0),),
    )
    assert stiffer.key() != a.key()


def test_traces_are_stored_for_plots_and_come_back_equal(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "results.jsonl"
    first = ex.map_points(_specs(keep_trace=True)[:1], workers=1, store=ResultStore(path))

    def must_not_run(spec: ex.PointSpec) -> ex.PointResult:
        raise AssertionError("the stored trace should have been used")

    monkeypatch.setattr(ex, "run_point", must_not_run)
    again = ex.map_points(_specs(keep_trace=True)[:1], workers=1, store=ResultStore(path))
    a, b = first[0].trace, again[0].trace
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.sleeve_position_m, b.sleeve_position_m)
    np.testing.assert_array_equal(a.vehicle_accel_m_s2, b.vehicle_accel_m_s2)


def test_a_local_dask_cluster_gives_the_same_results_as_local_processes() -> None:
    specs = _specs()
    local = ex.map_points(specs, workers=2)
    on_dask = ex.map_points(specs, workers=2, scheduler="local")
    for a, b in zip(local, on_dask, strict=True):
        assert a.spec.shift_force_n == b.spec.shift_force_n
        assert _same(a.metrics, b.metrics)


def test_an_unreachable_scheduler_is_one_clear_error() -> None:
    with pytest.raises(ClusterError, match=r"cannot reach the Dask scheduler at 'tcp://127"):
        run_on_dask(len, [[1]], "tcp://127.0.0.1:9", 1, lambda i, r: None, connect_timeout_s=1)


def test_a_change_of_the_model_code_changes_every_key(monkeypatch) -> None:
    from studies import sweep_store

    spec = _specs()[0]
    before = spec.key()
    monkeypatch.setitem(sweep_store._FINGERPRINTS, (), "another-model-version")
    assert spec.key() != before


def test_a_last_record_without_its_newline_is_not_joined_to_the_next(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    ex.map_points(_specs()[:1], workers=1, store=ResultStore(path))
    path.write_text(path.read_text().rstrip("\n"))  # complete record, no newline
    store = ResultStore(path)
    assert len(store) == 1 and store.partial_line_at is None
    ex.map_points(_specs()[:2], workers=1, store=store)
    assert len(ResultStore(path)) == 2
    assert store.added == 1


def test_nothing_left_to_run_needs_no_cluster(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    ex.map_points(_specs()[:1], workers=1, store=ResultStore(path))
    out = ex.map_points(_specs()[:1], scheduler="tcp://127.0.0.1:9", store=ResultStore(path))
    assert out[0].metrics["engaged"]


def test_the_points_run_now_are_counted_on_a_new_file_and_on_a_reused_one(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    store = ResultStore(path)
    ex.map_points(_specs()[:2], workers=1, store=store)
    assert store.added == 2  # a new file: every point ran now
    reused = ResultStore(path)
    ex.map_points(_specs()[:3], workers=1, store=reused)
    assert reused.added == 1 and len(reused) == 3  # two taken from it, one run now


def test_a_record_on_disk_is_counted_as_kept_when_the_signal_lands_before_it_is_counted(
    tmp_path: Path, monkeypatch
) -> None:
    store = ResultStore(tmp_path / "r.jsonl")
    store.add("a" * 24, "first", {"t_s": 0.1})
    real_fsync = __import__("os").fsync

    def fsync_then_signal(fd: int) -> None:
        real_fsync(fd)
        raise KeyboardInterrupt  # SIGTERM/Ctrl-C just after the line reached the disk

    monkeypatch.setattr("studies.sweep_store.os.fsync", fsync_then_signal)
    with pytest.raises(KeyboardInterrupt):
        store.add("b" * 24, "second", {"t_s": 0.2})
    assert len(store) == 1  # this object never counted the second record
    assert store.count_on_disk() == 2 == len((tmp_path / "r.jsonl").read_text().splitlines())
