"""Driving `mjlearn` in a child process for interrupt and kill tests, deterministically.

A test waits for a condition (a library mapped, a line on stderr, a file), then signals a process
that is certainly still running: `interrupt` stops it first (SIGSTOP), so the condition still holds
when the signal is sent, and lets it go on (SIGCONT) to handle it. No fixed sleep decides an outcome;
the waits only poll until the condition holds (or fail after a generous deadline).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

# Generous: the machine running the tests may be slow and loaded (MJLEARN_TEST_DEADLINE_S to change).
DEADLINE_S = float(os.environ.get("MJLEARN_TEST_DEADLINE_S", 600))
POLL_S = 0.005


def mjlearn_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "mjlearn", *args]


class Child:
    """A running `mjlearn` whose stderr is collected as it comes (readable while it runs)."""

    def __init__(self, argv: list[str], env: dict | None = None, new_session: bool = False):
        self.process = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            start_new_session=new_session,
        )
        self.pid = self.process.pid
        self._err: list[str] = []
        self._out: list[str] = []
        self._readers = [
            threading.Thread(target=self._read, args=(self.process.stderr, self._err), daemon=True),
            threading.Thread(target=self._read, args=(self.process.stdout, self._out), daemon=True),
        ]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream, into: list[str]) -> None:
        for line in stream:
            into.append(line)

    @property
    def stderr(self) -> str:
        return "".join(self._err)

    @property
    def stdout(self) -> str:
        return "".join(self._out)

    def wait_for(self, condition: Callable[[], bool], what: str) -> None:
        """Poll until `condition()` holds; fail if the process ends first or the deadline passes."""
        deadline = time.monotonic() + DEADLINE_S
        while not condition():
            if self.process.poll() is not None:
                raise AssertionError(
                    f"mjlearn ended (code {self.process.returncode}) before {what}:\n{self.stderr}"
                )
            if time.monotonic() > deadline:
                self.kill()
                raise AssertionError(f"no {what} within {DEADLINE_S:.0f} s:\n{self.stderr}")
            time.sleep(POLL_S)

    def wait_for_stderr(self, text: str) -> None:
        self.wait_for(lambda: text in self.stderr, f"{text!r} on stderr")

    def wait_for_library(self, library: str) -> None:
        self.wait_for(lambda: mapped(self.pid, library), f"{library} loaded")

    def interrupt(self, sig: int = signal.SIGINT) -> None:
        """Send `sig` while the process is stopped, so it certainly lands where the condition held."""
        os.kill(self.pid, signal.SIGSTOP)
        try:
            os.kill(self.pid, sig)
        finally:
            os.kill(self.pid, signal.SIGCONT)

    def finish(self, timeout: float = DEADLINE_S) -> int:
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise
        for reader in self._readers:
            reader.join(timeout=10)
        return code

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def mapped(pid: int, library: str) -> bool:
    """Whether process `pid` has a shared library whose path contains `library` mapped."""
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def children(pid: int) -> set[int]:
    """The pids of the live child processes of `pid` (from /proc)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.add(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """Whether `pid` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_until(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not {what} within {DEADLINE_S:.0f} s")
        time.sleep(POLL_S * 10)


def stderr_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]
