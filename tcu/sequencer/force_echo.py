"""Force echo: how many fresh SAC_Status frames it takes the reported force to follow a push.

A push starts when the modelled actuator force (the commands through the actuator's lag)
grows past ``threshold_n`` in a sense the reported force does not show yet: from rest, or a
reversal of a push (the disengagement's loop reverses as it brakes the sleeve). An actuator
reports that force within a frame or two; frames held up on the way (a queue ahead of them,
delays below the RX timeout) keep arriving every cycle and still show the sleeve before the
push. So a push that ``max_frames`` fresh frames in a row do not echo means the SAC_Status
values are older than they look. Cycles
without a fresh frame do not count (a sender that stalls is the RX timeout's business), and a
push that is never echoed at all (a jammed actuator reporting 0 N) is left to the phase
timeouts: only an echo that comes late is evidence. Pure and allocation-free per cycle.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ForceEcho:
    threshold_n: float
    max_frames: int
    waiting_frames: int = 0
    direction: float = 0.0  # sign of the push waiting for its echo, 0: none
    late: bool = False

    def reset(self) -> None:
        self.waiting_frames = 0
        self.direction = 0.0
        self.late = False

    def update(self, model_n: float, reported_n: float, fresh: bool) -> bool:
        """Take this cycle's modelled and reported force; True once an echo came late."""
        if self.direction == 0.0:
            self.late = False
            sense = 1.0 if model_n > 0.0 else -1.0
            if abs(model_n) >= self.threshold_n and reported_n * sense < self.threshold_n:
                self.direction = sense
                self.waiting_frames = 0
            return False
        if model_n * self.direction < self.threshold_n:
            self.direction = 0.0  # the push ended before its echo: no evidence either way
            return False
        if not fresh:
            return False
        if reported_n * self.direction >= self.threshold_n:
            self.late = self.waiting_frames > self.max_frames
            self.direction = 0.0
            return self.late
        self.waiting_frames += 1
        return False
