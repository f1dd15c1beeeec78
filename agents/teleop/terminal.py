"""The terminal side of the teleop: raw keys in, one status line out. POSIX ttys only.

cbreak mode (no line buffering, no echo, signals kept so Ctrl-C still interrupts);
the terminal's settings are restored on the way out, whatever happens.
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import tty
from collections.abc import Iterator

ESC = "\x1b"
# Arrow keys as terminals send them, in normal (CSI) and application (SS3) cursor mode.
ARROWS = {"A": "up", "B": "down", "C": "right", "D": "left"}


class KeyDecoder:
    """Bytes from the terminal to key names; an escape sequence split across reads is kept."""

    def __init__(self) -> None:
        self._pending = ""

    def feed(self, data: bytes) -> list[str]:
        text = self._pending + data.decode("utf-8", errors="ignore")
        self._pending = ""
        keys: list[str] = []
        i = 0
        while i < len(text):
            ch = text[i]
            if ch != ESC:
                keys.append(ch)
                i += 1
                continue
            rest = text[i + 1 :]
            if rest == "" or rest in ("[", "O"):
                self._pending = text[i:]  # the rest of the sequence is still on its way
                break
            if rest[0] in "[O":
                # CSI / SS3: parameters (digits, ';') then one final letter.
                j = 1
                while j < len(rest) and (rest[j].isdigit() or rest[j] == ";"):
                    j += 1
                if j == len(rest):
                    self._pending = text[i:]
                    break
                final = rest[j]
                if final in ARROWS:
                    keys.append(ARROWS[final])
                i += 1 + j + 1  # other sequences (F-keys, Home...) are dropped
                continue
            keys.append("esc")
            i += 1
        return keys

    def flush(self) -> list[str]:
        """A lone ESC that no sequence followed: the Escape key itself."""
        pending, self._pending = self._pending, ""
        return ["esc"] if pending == ESC else []


@contextlib.contextmanager
def cbreak(fd: int) -> Iterator[None]:
    """Keys one by one without echo; the terminal is restored on exit."""
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd, termios.TCSANOW)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def read_keys(fd: int, decoder: KeyDecoder, timeout_s: float) -> list[str] | None:
    """Keys typed within `timeout_s` (possibly none); None when the terminal is gone."""
    ready, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
    if not ready:
        return decoder.flush()
    try:
        data = os.read(fd, 256)
    except OSError:  # EIO: the terminal hung up
        return None
    if not data:
        return None
    return decoder.feed(data)
