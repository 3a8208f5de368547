"""Recording CAN traffic: candump ``-L`` log files (python-can's writer), optionally ASC/BLF.

The ``.log`` format is what ``candump -L`` prints and what ``cantools decode`` and
``canplayer`` read. Frames without a channel are written with ``default_channel``.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import can

from can_io.bus import BusOpenError

SUPPORTED_SUFFIXES = (".log", ".asc", ".blf")


def check_writable(path: Path, what: str) -> None:
    """Fail now, in one line, if ``path`` cannot be written: a long run must not find out at
    its end. Leaves no file behind that was not there."""
    existed = path.exists()
    if path.is_dir():
        raise BusOpenError(f"{what} {path} is a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise BusOpenError(f"cannot write {what} {path}: {exc.strerror or exc}") from None
    if not existed:
        path.unlink(missing_ok=True)


def _log_suffix(path: Path) -> str:
    """The log format's suffix, or a one-line error naming the supported ones."""
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise BusOpenError(
            f"log file {path}: unsupported suffix {suffix or '(none)'!r} "
            f"(use {', '.join(SUPPORTED_SUFFIXES)})"
        )
    return suffix


def check_log_path(path: str | Path) -> None:
    """The checks :class:`TrafficLog` makes on opening, without writing the file."""
    path = Path(path)
    _log_suffix(path)
    check_writable(path, "log file")


class TrafficLog:
    """Writes frames to a log file chosen by suffix: ``.log`` (candump -L), ``.asc``, ``.blf``.

    :meth:`write` never raises: a failing disk stops logging and counts ``write_errors``
    rather than stopping the control loop. Opening fails loudly with :class:`BusOpenError`.
    """

    def __init__(self, path: str | Path, *, default_channel: str = "vcan0") -> None:
        self.path = Path(path)
        suffix = _log_suffix(self.path)
        if any(ch.isspace() for ch in default_channel) or not default_channel:
            raise BusOpenError(f"log channel name {default_channel!r} must be one word")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            writer: can.Listener
            if suffix == ".log":
                writer = can.CanutilsLogWriter(self.path, channel=default_channel)
            elif suffix == ".asc":
                writer = can.ASCWriter(self.path)
            else:
                writer = can.BLFWriter(self.path)
        except OSError as exc:
            raise BusOpenError(f"cannot open log file {self.path}: {exc.strerror}") from exc
        self._writer: can.Listener | None = writer
        self.frames_written = 0
        self.write_errors = 0

    def write(self, frame: can.Message) -> None:
        """Append one frame (sent or received). Never raises."""
        if self._writer is None:
            return
        try:
            self._writer.on_message_received(frame)
            self.frames_written += 1
        except Exception:  # stop logging, keep controlling
            self.write_errors += 1
            self.close()

    def close(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.stop()
            except Exception:
                self.write_errors += 1

    def __enter__(self) -> TrafficLog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
