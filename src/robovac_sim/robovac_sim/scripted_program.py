"""The scripted test driver's program: parsed commands played against sim time.

Pure (no ROS): the fixture node feeds it the time and the ground-truth pose and sends
the duty cycles it returns. Steering is a plain proportional law on heading and
distance; it only has to make the robot go where a test wants it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


GOTO_TIMEOUT_S = 60.0


class ProgramError(ValueError):
    """A program line that cannot be understood."""


@dataclass(frozen=True)
class Step:
    op: str
    args: tuple


@dataclass(frozen=True)
class Command:
    duty: tuple
    vacuum: bool
    done: bool


_ARITY = {'wait': 1, 'duty': 3, 'goto': 2, 'turn': 1, 'vacuum': 1, 'lawnmower': 5}


def parse_program(lines: list[str]) -> list[Step]:
    steps: list[Step] = []
    for i, line in enumerate(lines):
        words = line.split()
        if not words:
            continue
        op, rest = words[0], words[1:]
        if op not in _ARITY:
            raise ProgramError(f'line {i}: unknown command {op!r} (one of {sorted(_ARITY)})')
        if len(rest) != _ARITY[op]:
            raise ProgramError(f'line {i}: {op} takes {_ARITY[op]} arguments, got {len(rest)}')
        if op == 'vacuum':
            if rest[0] not in ('on', 'off'):
                raise ProgramError(f'line {i}: vacuum takes on or off, got {rest[0]!r}')
            steps.append(Step(op, (rest[0] == 'on',)))
            continue
        try:
            args = tuple(float(w) for w in rest)
        except ValueError:
            raise ProgramError(f'line {i}: {op} needs numbers, got {rest}') from None
        if not all(math.isfinite(a) for a in args):
            raise ProgramError(f'line {i}: {op} needs finite numbers, got {rest}')
        if op == 'lawnmower':
            steps += [Step('goto', p) for p in lawnmower(*args)]
        else:
            steps.append(Step(op, args))
    return steps


def lawnmower(x0, y0, x1, y1, spacing) -> list[tuple]:
    if spacing <= 0:
        raise ProgramError(f'lawnmower spacing must be > 0, got {spacing}')
    points, y, forward = [], y0, True
    while (y <= y1 + 1e-9) if y1 >= y0 else (y >= y1 - 1e-9):
        row = [(x0, y), (x1, y)] if forward else [(x1, y), (x0, y)]
        points += row
        forward = not forward
        y += spacing if y1 >= y0 else -spacing
    return points


class ScriptedProgram:
    def __init__(self, steps: list[Step], max_duty: float = 0.6, goal_tolerance_m: float = 0.05):
        self.steps = steps
        self.index = 0
        self.step_start = None
        self.vacuum = False
        self.max_duty = max_duty
        self.tolerance = goal_tolerance_m

    def command(self, t: float, pose: tuple) -> Command:
        while self.index < len(self.steps):
            step = self.steps[self.index]
            if self.step_start is None:
                self.step_start = t
            duty, finished = self._run(step, t - self.step_start, pose)
            if not finished:
                return Command(duty, self.vacuum, False)
            self.index += 1
            self.step_start = None
        return Command((0.0, 0.0), self.vacuum, True)

    def _run(self, step: Step, elapsed: float, pose: tuple):
        if step.op == 'vacuum':
            self.vacuum = step.args[0]
            return (0.0, 0.0), True
        if step.op == 'wait':
            return (0.0, 0.0), elapsed >= step.args[0]
        if step.op == 'duty':
            left, right, duration = step.args
            return (left, right), elapsed >= duration
        if step.op == 'turn':
            err = _wrap(step.args[0] - pose[2])
            if abs(err) < 0.03:
                return (0.0, 0.0), True
            w = max(-0.4, min(0.4, 1.2 * err))
            w = math.copysign(max(abs(w), 0.12), w)
            return (-w, w), False
        x, y = step.args
        dx, dy = x - pose[0], y - pose[1]
        dist = math.hypot(dx, dy)
        if dist < self.tolerance or elapsed > GOTO_TIMEOUT_S:   # a fixture never hangs
            return (0.0, 0.0), True
        err = _wrap(math.atan2(dy, dx) - pose[2])
        if abs(err) > 0.6:                   # turn on the spot first
            w = math.copysign(0.35, err)
            return (-w, w), False
        v = min(self.max_duty, 0.15 + 1.5 * dist) * math.cos(err)
        w = 0.8 * err
        return (max(-1.0, min(1.0, v - w)), max(-1.0, min(1.0, v + w))), False


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))
