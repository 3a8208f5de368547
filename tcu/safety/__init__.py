"""Safety: the output guard that re-checks every command before it leaves the core."""

from tcu.safety.guard import GuardedCommand, OutputGuard

__all__ = ["GuardedCommand", "OutputGuard"]
