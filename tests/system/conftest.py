"""Running the real bringup as a user would, in an isolated ROS domain per run."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
FLOORPLANS = REPO.parent / 'shared' / 'floorplans'
DEFAULT_WORLD = REPO / 'src/robovac_bringup/robovac_bringup/worlds/living_room.yaml'


def floorplan(name: str) -> Path:
    path = FLOORPLANS / f'{name}.yaml'
    if not path.exists():
        pytest.skip(f'shared floor plans not found at {FLOORPLANS}')
    return path


def isolated_env() -> dict:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(random.Random(os.getpid() ^ time.time_ns()).randint(100, 200))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    return env


def wait_for(condition, timeout_s: float, what: str, proc: subprocess.Popen | None = None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f'bringup exited ({proc.returncode}) before {what}')
        time.sleep(0.1)
    raise AssertionError(f'timed out after {timeout_s:.0f} s waiting for {what}')


def csv_rows(path: Path) -> int:
    try:
        return max(0, sum(1 for _ in open(path)) - 1)
    except FileNotFoundError:
        return 0


def last_sim_time(path: Path) -> float:
    try:
        lines = open(path).read().strip().splitlines()
        return float(lines[-1].split(',')[0]) if len(lines) > 1 else 0.0
    except (FileNotFoundError, ValueError):
        return 0.0


class BringupRun:
    """One ``robovac-bringup`` subprocess with its run folder and ROS domain."""

    def __init__(self, out: Path, *args: str, env: dict | None = None):
        self.out = out
        self.env = env or isolated_env()
        self.argv = [sys.executable, '-m', 'robovac_bringup.bringup', '--out', str(out),
                     '--quiet', *args]
        self.proc: subprocess.Popen | None = None

    def start(self) -> 'BringupRun':
        self.out.mkdir(parents=True, exist_ok=True)
        self.log = open(self.out / 'bringup.log', 'wb')
        self.proc = subprocess.Popen(self.argv, env=self.env, stdout=self.log,
                                     stderr=subprocess.STDOUT)
        return self

    def wait(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(timeout=30)
            raise AssertionError(f'bringup did not finish in {timeout_s:.0f} s; '
                                 f'log: {self.bringup_log()[-2000:]}')

    def bringup_log(self) -> str:
        return (self.out / 'bringup.log').read_text(errors='replace')

    def node_log(self, name: str) -> str:
        return (self.out / 'logs' / f'{name}.log').read_text(errors='replace')

    def child_pids(self) -> dict[str, int]:
        """Our run's node processes, found by the params file they were started with."""
        marker = str(self.out / 'params.yaml')
        found = {}
        for proc_dir in Path('/proc').iterdir():
            if not proc_dir.name.isdigit():
                continue
            try:
                cmd = (proc_dir / 'cmdline').read_bytes().split(b'\0')
            except OSError:
                continue
            words = [c.decode(errors='replace') for c in cmd]
            if marker in words and '-m' in words:
                found[words[words.index('-m') + 1].rsplit('.', 1)[-1]] = int(proc_dir.name)
        return found

    def metrics(self) -> dict:
        import json
        return json.loads((self.out / 'metrics.json').read_text())

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        if getattr(self, 'log', None):
            self.log.close()


def world_with_hole(tmp: Path, source: Path, polygon, name='with_hole') -> Path:
    """A real floor plan with a drop added, for the fall test."""
    data = yaml.safe_load(source.read_text())
    data['name'] = name
    data['holes'] = [{'polygon': [list(p) for p in polygon], 'depth': 0.3}]
    path = tmp / f'{name}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path
