"""The README says what the code does: its demo excerpt is what the demo prints, and its
cansend lines are frames of the contract."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from can_io.codec import Codec

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
TCU = str(Path(sys.executable).with_name("tcu"))


def _excerpt() -> list[str]:
    """The lines of the code block that follows "An excerpt of `make demo`"."""
    after = README.split("An excerpt of `make demo`", 1)[1]
    block = after.split("```", 2)[1]
    return [line for line in block.splitlines() if line.strip() and line.strip() != "..."]


def test_the_demo_excerpt_is_what_the_demo_prints() -> None:
    printed = subprocess.run([TCU, "demo"], capture_output=True, text=True, timeout=300)
    assert printed.returncode == 0, printed.stderr
    lines = printed.stdout.splitlines()
    missing = [line for line in _excerpt() if line not in lines]
    assert not missing, f"README lines the demo no longer prints: {missing}"


def test_the_cansend_examples_are_frames_of_the_contract() -> None:
    codec = Codec()
    examples = re.findall(r"`cansend vcan0 ([0-9A-Fa-f]{3})#([0-9A-Fa-f]*)` \(`(\w+)`", README)
    assert len(examples) >= 2
    for frame_id, data, name in examples:
        spec = codec.message(name)
        assert int(frame_id, 16) == spec.frame_id, name
        assert len(bytes.fromhex(data)) == spec.length, name
        codec.decode_payload(name, bytes.fromhex(data))  # decodes without error
