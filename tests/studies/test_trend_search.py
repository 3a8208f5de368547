"""The mechanism search's scoring, pinned on the shipped parameters and on records."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from plant_sim.params import ParameterError, load_params
from studies import trend_search as ts


def test_shipped_parameters_hold_eight_directions_and_invert_the_inertia_one() -> None:
    record = ts.evaluate({})
    assert record["holding"] == 8, record["directions"]
    assert [d for d, ok in record["directions"].items() if not ok] == ["inertia_t_s_up"]
    assert record["inertia_t_s_rise"] < 0.0  # the known deviation, docs/model-results.md


def test_directions_read_the_sweeps() -> None:
    paper_like = {
        "inertia": {"t_s_s": [0.10, 0.11, 0.13], "jerk_max_m_s3": [6.6, 7.0, 7.9]},
        "force": {"t_s_s": [0.091, 0.084, 0.081], "jerk_max_m_s3": [5.9, 7.0, 7.8]},
        "stiffness": {"t_s_s": [0.08, 0.10], "jerk_max_m_s3": [8.0, 6.0]},
        "speed_diff": {"t_s_s": [0.10, 0.06, 0.05, 0.09], "jerk_max_m_s3": [6, 9, 12, 20]},
    }
    assert all(ts.directions(paper_like).values())
    paper_like["speed_diff"]["t_s_s"][3] = 0.04  # too large no longer lengthens t_s
    assert not ts.directions(paper_like)["speed_diff_too_large_both_up"]


def test_a_variant_sets_the_limiter_beyond_the_offset_and_the_sign() -> None:
    base = load_params()
    params, sign = ts.variant_params(
        base,
        {
            "spring.dog_offset_fraction": 0.5,
            "limiter_margin_rad": 0.01,
            "speed_difference_sign": 0.2,
        },
    )
    assert sign == -1.0
    assert params.spring.limiter_angle_rad == pytest.approx(0.5 * math.pi / 16 + 0.01)
    with pytest.raises(ParameterError, match=r"sleeve\.mass_kg"):
        ts.variant_params(base, {"sleeve.mass_kg": -1.0})


def test_samples_cover_the_space_reproducibly() -> None:
    a, b = ts.sample_variants(20, seed=3), ts.sample_variants(20, seed=3)
    assert a == b
    for name, dim in ts.SPACE.items():
        values = [v[name] for v in a]
        assert dim.lo <= min(values) and max(values) <= dim.hi
        assert max(values) - min(values) > 0.5 * (dim.hi - dim.lo) * (0.1 if dim.log else 1)


def test_summary_of_a_results_file_and_a_broken_line(tmp_path: Path, capsys) -> None:
    good = ts.evaluate({})
    path = tmp_path / "r.jsonl"
    path.write_text(json.dumps(good) + "\n" + json.dumps({"variant": {}, "not_engaged": 2}) + "\n")
    assert ts.main(["summary", str(path)]) == 0
    out = capsys.readouterr().out
    assert "variants 2: engaged at every point 1" in out
    assert "8: 1" in out and "inertia_t_s_up 1" in out
    path.write_text("{not json}\n")
    assert ts.main(["summary", str(path)]) == 2
    assert "r.jsonl:1: not a JSON record" in capsys.readouterr().err
    path.write_text("5\n")
    assert ts.main(["summary", str(path)]) == 2
    assert "r.jsonl:1: not a trend-search record" in capsys.readouterr().err
    path.write_text('{"variant": {}, "directions": {}}\n')
    assert ts.main(["summary", str(path)]) == 2
    assert "not a trend-search record" in capsys.readouterr().err
