"""Fixtures of the CAN layer tests."""

from __future__ import annotations

import pytest

from can_io import Codec


@pytest.fixture(scope="session")
def codec() -> Codec:
    """The project's contract (loaded once; tests that encode pass explicit counters)."""
    return Codec()
