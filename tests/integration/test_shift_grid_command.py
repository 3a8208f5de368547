"""`tcu shift-grid`: its arguments, checked before the run, and one point of the grid."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest

from plant_sim.params import load_params
from studies import shift_grid, shift_tradeoff
from studies.commands import shift_grid as shift_grid_command
from tcu.cli import UserError
from tcu.config import TcuConfig


def parsed(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    shift_grid_command.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_the_grid_covers_both_directions_three_speeds_three_torques_and_both_synchronizers() -> (
    None
):
    points = shift_grid.grid_points()
    assert len(points) == 2 * 3 * 3 * 2
    assert {p.direction for p in points} == {"up", "down"}
    assert {p.vehicle_speed_m_s for p in points} == {5.0, 10.0, 15.0}
    assert {p.driver_torque_nm for p in points} == {20.0, 60.0, 100.0}
    assert {p.synchronizer for p in points} == {"spring", "cone"}


def test_a_scaled_plant_parameter_is_the_shipped_value_times_the_factor() -> None:
    params = shift_grid_command._params(
        parsed("--plant-scale", "powertrain.half_shaft_stiffness_nm_rad=0.7")
    )
    shipped = load_params().powertrain.half_shaft_stiffness_nm_rad
    assert params.powertrain.half_shaft_stiffness_nm_rad == pytest.approx(0.7 * shipped)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--plant-scale", "powertrain.half_shaft_stiffness_nm_rad"), r"expects KEY=FACTOR"),
        (("--plant-scale", "powertrain.half_shaft_stiffness_nm_rad=soft"), r"is not a number"),
        (("--plant-scale", "powertrain.half_shaft_stiffness_nm_rad=-1"), r"factor must be > 0"),
        (("--plant-scale", "powertrain.no_such_key=2"), r"no_such_key"),
        (("--plant-scale", "sim.integrator=2"), r"not a numeric parameter"),
    ],
)
def test_a_bad_plant_scale_is_refused_in_one_line(argv: tuple[str, ...], message: str) -> None:
    with pytest.raises(UserError, match=message):
        shift_grid_command._params(parsed(*argv))


def test_an_unwritable_output_directory_is_refused_before_the_run(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(UserError, match=r"--out .*cannot write there"):
        shift_grid_command.run(parsed("--out", str(blocker / "sub")))


@pytest.mark.parametrize("text", ["", "fast", "3,,x"])
def test_a_bad_jerk_sweep_is_refused_in_one_line(text: str) -> None:
    with pytest.raises(UserError, match=r"--jerk-sweep"):
        shift_tradeoff.jerk_values(text)


def test_a_jerk_out_of_the_calibrations_range_is_refused_naming_the_key() -> None:
    with pytest.raises(UserError, match=r"torque_shaping\.shift_jerk_max_m_s3"):
        shift_tradeoff.with_shift_jerk(TcuConfig(), 0.0)


def test_one_point_engages_and_reports_every_figure() -> None:
    point = shift_grid.GridPoint("up", 10.0, 60.0, "spring")
    row = shift_grid.run_point(point, TcuConfig(), load_params())
    assert row.engaged
    for value in (row.jerk_max_m_s3, row.t_p_s, row.request_to_in_gear_s, row.shuffle_p2p_m_s2):
        assert math.isfinite(value) and value > 0.0
    document = row.as_dict()
    assert document["direction"] == "up" and document["engaged"] is True


def _row(point: shift_grid.GridPoint, phase: float, jerk: float, engaged: bool = True):
    return shift_grid.GridRow(point, phase, engaged, jerk, jerk, 0.4, 0.1, 0.8, 0.02)


def test_the_phases_spread_evenly_over_one_pitch_from_zero() -> None:
    assert shift_grid.dog_phases(1) == [0.0]
    assert shift_grid.dog_phases(4) == [0.0, 0.25, 0.5, 0.75]


def test_a_points_band_is_its_min_median_and_worst_over_the_phases() -> None:
    a = shift_grid.GridPoint("up", 10.0, 60.0, "spring")
    b = shift_grid.GridPoint("down", 10.0, 60.0, "spring")
    rows = [_row(a, 0.0, 9.0), _row(a, 0.5, 14.0), _row(a, 0.25, 8.0), _row(b, 0.0, 7.0)]
    first, second = shift_grid.bands(rows)
    assert first.point == a and first.runs == 3 and first.engaged == 3
    assert first.jerk_band_m_s3 == (8.0, 9.0, 14.0)
    assert second.point == b and second.jerk_band_m_s3 == (7.0, 7.0, 7.0)


def test_a_phase_that_never_shifted_leaves_no_worst_figure_behind() -> None:
    a = shift_grid.GridPoint("up", 10.0, 60.0, "spring")
    (band,) = shift_grid.bands([_row(a, 0.0, 9.0), _row(a, 0.5, math.nan, engaged=False)])
    assert band.engaged == 1
    assert math.isnan(band.jerk_band_m_s3[2])  # the worst is unknown, not 9
    assert band.as_dict()["jerk_band_m_s3"][2] is None
    table = shift_grid.format_band_table([band])
    assert "1/2" in table


@pytest.mark.parametrize("count", ["0", "65"])
def test_a_phase_count_out_of_range_is_refused_before_the_run(count: str) -> None:
    with pytest.raises(UserError, match=r"--phases must be in \[1, 64\]"):
        shift_grid_command.run(parsed("--phases", count))
