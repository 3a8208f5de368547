"""Shift sequencer: phases, events, the events -> reactions table and the state machine."""

from tcu.sequencer.readings import Validity
from tcu.sequencer.sequencer import Sequencer
from tcu.sequencer.table import REACTIONS, Action, Event, Reaction, reaction_for

__all__ = ["REACTIONS", "Action", "Event", "Reaction", "Sequencer", "Validity", "reaction_for"]
