"""ForceEcho: a push that SAC_Status echoes late shows values older than they look."""

from __future__ import annotations

from tcu.sequencer.force_echo import ForceEcho


def _feed(echo: ForceEcho, reported_after_frames: int, stalled_cycles: int = 0) -> bool:
    """A 250 N push from rest, its echo in the frame ``reported_after_frames`` fresh frames on;
    ``stalled_cycles`` cycles without a fresh frame come first. True when flagged."""
    assert not echo.update(0.0, 0.0, fresh=True)
    flagged = echo.update(60.0, 0.0, fresh=True)  # the push starts: the model past 5 N
    for _ in range(stalled_cycles):
        flagged |= echo.update(150.0, 0.0, fresh=False)
    for _ in range(reported_after_frames):
        flagged |= echo.update(200.0, 0.0, fresh=True)
    flagged |= echo.update(220.0, 40.0, fresh=True)
    return flagged


def test_a_push_echoed_in_the_next_frames_is_not_late() -> None:
    for frames in (0, 1, 2):
        assert not _feed(ForceEcho(threshold_n=5.0, max_frames=2), frames)


def test_a_push_echoed_after_more_fresh_frames_is_late() -> None:
    echo = ForceEcho(threshold_n=5.0, max_frames=2)
    assert _feed(echo, 3)
    assert echo.late


def test_cycles_without_a_fresh_frame_do_not_count() -> None:
    # a sender that stalls for 10 cycles, then reports the push at once: not held-up frames
    assert not _feed(ForceEcho(threshold_n=5.0, max_frames=2), 1, stalled_cycles=10)


def test_a_push_never_echoed_is_left_to_the_phase_timeout() -> None:
    echo = ForceEcho(threshold_n=5.0, max_frames=2)
    echo.update(60.0, 0.0, fresh=True)
    # a jammed actuator reports 0 N for as long as the push lasts
    assert not any(echo.update(250.0, 0.0, fresh=True) for _ in range(200))
    # the push ends unanswered: no evidence, and the next push is watched afresh
    assert not echo.update(0.0, 0.0, fresh=True)
    assert echo.direction == 0.0


def test_an_echo_in_the_other_direction_is_no_echo() -> None:
    echo = ForceEcho(threshold_n=5.0, max_frames=2)
    echo.update(-60.0, 0.0, fresh=True)
    # frames still showing an older push the other way
    assert not any(echo.update(-200.0, 150.0, fresh=True) for _ in range(4))
    assert echo.update(-220.0, -40.0, fresh=True)


def _reverse(echo: ForceEcho, reported_after_frames: int) -> bool:
    """A steady 200 N push, echoed, reversed to -200 N; the reversal's echo in the frame
    ``reported_after_frames`` fresh frames on (the frames before still show the old push
    decaying). True when flagged."""
    flagged = echo.update(200.0, 0.0, fresh=True)
    flagged |= echo.update(200.0, 200.0, fresh=True)  # the push from rest, echoed at once
    flagged |= echo.update(-60.0, 190.0, fresh=True)  # the model reverses past -5 N
    for _ in range(reported_after_frames):
        flagged |= echo.update(-180.0, 120.0, fresh=True)
    flagged |= echo.update(-200.0, -40.0, fresh=True)
    return flagged


def test_a_reversal_echoed_in_the_next_frames_is_not_late() -> None:
    for frames in (0, 1, 2):
        assert not _reverse(ForceEcho(threshold_n=5.0, max_frames=2), frames)


def test_a_reversal_echoed_after_more_fresh_frames_is_late() -> None:
    # frames held up behind another message's delay show the old push for as long as the
    # loop has been pushing the other way: the loop's reversal is as good a probe as a start
    echo = ForceEcho(threshold_n=5.0, max_frames=2)
    assert _reverse(echo, 3)
    assert echo.late
