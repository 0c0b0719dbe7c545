"""Child processes of the bringup: start, watch, restart with backoff, clean exit.

Every child runs in its own session (so a Ctrl-C in the terminal reaches only the
bringup, which then stops the children in order) and asks the kernel to SIGTERM it
should the bringup die, so no node outlives its run.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    # A bringup started as a background job of a script inherits SIGINT ignored, and
    # so would every node: stop() would then wait out SIGINT and fall back to SIGTERM.
    # Each node gets the default back, so Python's KeyboardInterrupt shuts it down.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class ChildSpec:
    name: str
    argv: list[str]
    restart: bool = True          # False: the run cannot go on without it (the world)


@dataclass
class Child:
    spec: ChildSpec
    proc: subprocess.Popen | None = None
    restarts: int = 0
    next_start: float = 0.0
    failed: bool = False
    exit_codes: list = field(default_factory=list)


class Supervisor:
    def __init__(self, env: dict, log_dir: Path, say: Callable[[str], None] = print,
                 backoff_s: float = 0.5, max_backoff_s: float = 8.0, max_restarts: int = 5):
        self.env = env
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.say = say
        self.backoff_s = backoff_s
        self.max_backoff_s = max_backoff_s
        self.max_restarts = max_restarts
        self.children: dict[str, Child] = {}
        self.stopping = False
        self.fatal: str | None = None

    def start(self, spec: ChildSpec) -> None:
        child = self.children.setdefault(spec.name, Child(spec))
        log = open(self.log_dir / f'{spec.name}.log', 'ab')
        child.proc = subprocess.Popen(spec.argv, env=self.env, stdout=log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True, preexec_fn=_die_with_parent)
        log.close()

    def pids(self) -> dict[str, int]:
        return {n: c.proc.pid for n, c in self.children.items()
                if c.proc is not None and c.proc.poll() is None}

    def poll(self) -> None:
        """Restart children that died, with exponential backoff; note fatal deaths."""
        now = time.monotonic()
        for name, child in self.children.items():
            if self.stopping or child.failed:
                continue
            if child.proc is None:
                if now >= child.next_start:
                    self.start(child.spec)
                    self.say(f'[bringup] restarted {name} (restart {child.restarts})')
                continue
            code = child.proc.poll()
            if code is None:
                continue
            child.exit_codes.append(code)
            child.proc = None
            if not child.spec.restart:
                self.fatal = f'{name} exited with code {code}; see {self.log_dir / name}.log'
                child.failed = True
                continue
            if child.restarts >= self.max_restarts:
                self.say(f'[bringup] {name} died {child.restarts + 1} times; giving up on it')
                child.failed = True
                continue
            delay = min(self.backoff_s * 2 ** child.restarts, self.max_backoff_s)
            child.restarts += 1
            child.next_start = now + delay
            self.say(f'[bringup] {name} exited with code {code}; restarting in {delay:.1f} s')

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGINT every child (nodes shut down cleanly), then SIGTERM, then SIGKILL."""
        self.stopping = True
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0),
                            (signal.SIGKILL, 2.0)):
            alive = [c.proc for c in self.children.values()
                     if c.proc is not None and c.proc.poll() is None]
            if not alive:
                break
            for proc in alive:
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait_s
            while time.monotonic() < deadline and any(p.poll() is None for p in alive):
                time.sleep(0.05)
            if sig != signal.SIGINT:
                names = [n for n, c in self.children.items() if c.proc in alive]
                self.say(f'[bringup] sent {sig.name} to {names}')
