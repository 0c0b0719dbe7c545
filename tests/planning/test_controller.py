"""MotionController, the controller node's pure core, in closed loop with a small plant
(unicycle, the motors' 0.1 s lag and deadband, an optional wall that either stalls the
wheels or lets them slip): following to the goal, the silence rule, external
overrides, the predictive check, BLOCKED, collisions and the back-off state machine,
the accelerometer's impact check against slip (and the measurement behind it), bad
inputs, and the cost of one cycle."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from robovac_planning.config_space import (
    OCCUPIED,
    GridGeometry,
    PlanningConfigError,
    inflate,
)
from robovac_planning.controller import (
    BACKING_OFF,
    FAILED,
    FOLLOWING,
    GRAVITY_M_S2,
    REACHED,
    WAITING_REPLAN,
    ImpactConfig,
    ImpactDetector,
    MotionConfig,
    MotionController,
    MotionControllerConfig,
    PredictConfig,
)
from jamb_sonar import side_sonar_ranges
from robovac_planning.crossing import CrossingConfig, first_throat
from robovac_planning.path_smoothing import straight_through_throats
from robovac_planning.safety import SafetyConfig

DT = 0.05
FLOOR = 0.03
RADIUS = 0.165


class Plant:
    """The robot as the controller sees it through its sensors.

    Wheels follow the duty through a 0.1 s lag above a 0.05 deadband (0.35 m/s at full
    duty, +-2% gain mismatch). A wall at x = wall_x stops the body's forward motion in
    +x; ``slip``: the wheels keep turning (what the simulator does), else they stall.
    accel_x mimics /imu/data: the body's acceleration, plus the +0.5 m/s^2 that gravity
    leaks in while the wheels drive (the body pitches on its casters; in the simulator
    it stays while the wheels push against a wall), plus noise."""

    def __init__(self, pose=(0.0, 0.0, 0.0), wall_x=None, slip=False, seed=0, noise=0.05):
        self.x, self.y, self.th = pose
        self.wall_x = wall_x
        self.slip = slip
        self.wl = self.wr = 0.0
        self.v = self.w = 0.0
        self.accel = 0.0
        self.rng = np.random.default_rng(seed)
        self.noise = noise
        self.contact = False

    @staticmethod
    def _target(duty, gain):
        d = max(-1.0, min(1.0, duty))
        if abs(d) < 0.05:
            return 0.0
        return math.copysign(gain * 0.35 * (abs(d) - 0.05) / 0.95, d)

    def step(self, duty, dt=DT):
        a = 1.0 - math.exp(-dt / 0.1)
        self.wl += (self._target(duty[0], 0.98) - self.wl) * a
        self.wr += (self._target(duty[1], 1.02) - self.wr) * a
        v, w = (self.wl + self.wr) / 2.0, (self.wr - self.wl) / 0.235
        nx = self.x + v * dt * math.cos(self.th)
        self.contact = self.wall_x is not None and nx > self.wall_x - RADIUS and \
            v * math.cos(self.th) > 0
        if self.contact:
            nx, v = self.x, 0.0
            if not self.slip:
                self.wl = self.wr = 0.0
        driven = abs(self.wl + self.wr) / 2.0 > 0.01
        self.accel = (v - self.v) / dt + (0.5 if driven else 0.0) + \
            self.noise * self.rng.standard_normal()
        self.v, self.w = v, w
        self.th += w * dt
        self.x = nx
        self.y += v * dt * math.sin(self.th)

    @property
    def pose(self):
        return (self.x, self.y, self.th)


class Loop:
    """Controller + plant at 20 Hz, the sensors clear unless told otherwise."""

    def __init__(self, ctrl=None, plant=None, sonar=math.inf, t0=10.0):
        self.ctrl = ctrl or MotionController()
        self.plant = plant or Plant()
        self.t = t0
        self.sonar = {'left': sonar, 'center': sonar, 'right': sonar}
        self.cliff = {'left': FLOOR, 'right': FLOOR}
        self.out = None
        self.log = []

    def feed_sensors(self):
        for name, r in self.sonar.items():
            self.ctrl.update_sonar(name, r, self.t)
        for name, r in self.cliff.items():
            self.ctrl.update_cliff(name, r, self.t)

    def tick(self, pose='plant'):
        self.t = round(self.t + DT, 9)
        self.feed_sensors()
        p = self.plant
        self.ctrl.update_imu(self.t, p.accel)
        self.pose = p.pose if pose == 'plant' else pose
        self.out = self.ctrl.step(self.t, self.pose, (p.wl, p.wr), p.w)
        self.log.append(self.out)
        p.step(self.out.duty)
        return self.out

    def run(self, seconds, until=None):
        for _ in range(round(seconds / DT)):
            out = self.tick()
            if until is not None and until(out):
                return out
        return self.out


def wall_map(wall_x=2.0, size=(3.0, 4.0)):
    """A map with everything at x >= wall_x occupied, origin (0, -2)."""
    res = 0.05
    h, w = round(size[1] / res), round(size[0] / res)
    occ = np.zeros((h, w), np.int8)
    occ[:, round(wall_x / res):] = OCCUPIED
    return inflate(occ, GridGeometry(res, 0.0, -size[1] / 2))


# --- the pipeline -------------------------------------------------------------------------

def test_silence_rule_and_no_pose_give_zero_duty():
    ctrl = MotionController()
    ctrl.set_path([(1.0, 0.0)])
    out = ctrl.step(1.0, (0.0, 0.0, 0.0), (0.0, 0.0), 0.0)      # no sensor has reported
    assert out.duty == (0.0, 0.0) and out.cmd == (0.0, 0.0)
    assert any(r.startswith('stale:sonar') for r in out.reasons)
    assert out.status == 'FOLLOWING goal=1.000,0.000'
    ctrl = MotionController()
    ctrl.set_path([(1.0, 0.0)])
    loop = Loop(ctrl)
    loop.feed_sensors()
    out = ctrl.step(loop.t, None, (0.0, 0.0), 0.0)                # sensors, but no pose yet
    assert out.duty == (0.0, 0.0) and 'no_pose' in out.reasons
    # a pose older than pose_timeout_s stops the robot too
    ctrl.step(loop.t + 0.05, (0.0, 0.0, 0.0), (0.0, 0.0), 0.0)
    out = ctrl.step(loop.t + 0.10, (0.0, 0.0, 0.0), (0.0, 0.0), 0.0, pose_stamp_s=loop.t - 1.0)
    assert out.duty == (0.0, 0.0) and 'stale:pose' in out.reasons


def test_follows_a_path_to_the_goal_and_holds_zero():
    loop = Loop()
    loop.ctrl.set_path([(0.0, 0.0), (1.0, 0.0), (1.0, 0.8)])
    out = loop.tick()
    assert out.status == 'FOLLOWING goal=1.000,0.800' and out.source == 'pid'
    assert out.request == (pytest.approx(out.cmd[0]), pytest.approx(out.cmd[1]))
    out = loop.run(20.0, until=lambda o: o.state == REACHED)
    assert out.status == 'GOAL_REACHED goal=1.000,0.800'
    assert math.hypot(loop.plant.x - 1.0, loop.plant.y - 0.8) < 0.05
    assert loop.t - 10.0 < 12.0                     # 1.8 m at up to 0.3 m/s, turns included
    later = loop.run(1.0)
    assert later.duty == (0.0, 0.0) and later.request is None and later.source == 'none'
    assert loop.ctrl.collisions == 0


def test_empty_plan_stops_and_goes_idle():
    loop = Loop()
    loop.ctrl.set_path([(2.0, 0.0)])
    loop.run(1.0)
    assert loop.out.cmd[0] > 0.1
    loop.ctrl.set_path([])
    out = loop.tick()
    assert out.status == 'IDLE' and out.cmd == (0.0, 0.0)
    assert out.duty[0] < 0.0 and out.duty[1] < 0.0          # braking, not coasting
    assert loop.run(0.15).duty == (0.0, 0.0)                 # then no torque held
    with pytest.raises(PlanningConfigError):
        loop.ctrl.set_path([(1.0, math.nan)])
    assert loop.ctrl.status == 'IDLE'


def test_external_command_overrides_while_fresh_then_expires():
    loop = Loop()
    assert loop.tick().cmd == (0.0, 0.0)                         # idle: zero
    assert loop.ctrl.external_command(0.2, 0.1, loop.t)
    out = loop.tick()
    assert out.source == 'external' and out.cmd == (0.2, 0.1) and out.request is None
    assert out.duty[0] > 0 and out.duty[1] > out.duty[0]
    loop.run(0.4)
    assert loop.out.source == 'external'
    out = loop.run(0.2)                                          # > 0.5 s since receipt
    assert out.source == 'none' and out.cmd == (0.0, 0.0)
    # while following, the PID is overridden, and comes back after the timeout
    loop.ctrl.set_path([(3.0, 0.0)])
    loop.ctrl.external_command(0.0, 0.5, loop.t)
    out = loop.tick()
    assert (out.source, out.cmd, out.status) == ('external', (0.0, 0.5), 'FOLLOWING goal=3.000,0.000')
    out = loop.run(0.6)
    assert out.source == 'pid' and out.request is not None
    # non-finite commands are refused
    assert not loop.ctrl.external_command(math.nan, 0.0, loop.t)
    assert not loop.ctrl.external_command(0.1, math.inf, loop.t)
    assert loop.tick().source == 'pid'


def test_external_command_goes_through_the_predictive_check_and_the_safety_layer():
    loop = Loop(plant=Plant(pose=(1.6, 0.0, 0.0)))
    loop.ctrl.set_map(wall_map(2.0))                # robot rim 0.235 m from the wall
    loop.ctrl.external_command(0.3, 0.0, loop.t)
    out = loop.tick()
    assert out.source == 'external' and 0.0 <= out.cmd[0] < 0.3
    assert any(r.startswith('predict:') for r in out.reasons)
    loop.ctrl.set_map(None)
    loop.sonar['center'] = 0.03                     # 1.5 cm ahead of the rim
    loop.ctrl.external_command(0.3, 0.0, loop.t)
    out = loop.tick()
    assert out.cmd[0] == 0.0 and 'obstacle:center' in out.reasons
    loop.ctrl.external_command(-0.3, 0.0, loop.t)   # backing away is allowed, capped
    out = loop.tick()
    assert out.cmd[0] == pytest.approx(-0.10) and 'reverse_limit' in out.reasons


def test_predictive_check_stops_short_of_a_map_wall_looks_then_blocked():
    loop = Loop()
    loop.ctrl.set_map(wall_map(2.0))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])    # a goal inside the wall
    loop.run(30.0, until=lambda o: o.status.startswith('BLOCKED'))
    assert loop.out.status == 'BLOCKED goal=2.500,0.000'
    rim_gap = 2.0 - (loop.plant.x + RADIUS)
    assert 0.0 < rim_gap < 0.15, rim_gap            # crept up, then stopped short
    assert loop.ctrl.collisions == 0
    # held, it first looked left and right on the spot, once
    assert loop.ctrl.looks == 1
    look = [o for o in loop.log if 'look' in o.reasons]
    assert all(o.cmd[0] == 0.0 for o in look)
    turned = [o.cmd[1] for o in look]
    assert max(turned) > 0.3 and min(turned) < -0.3
    loop.ctrl.set_map(wall_map(2.8))                # the map changes its mind
    out = loop.run(1.0)
    assert out.status == 'FOLLOWING goal=2.500,0.000' and out.cmd[0] > 0.0


@pytest.mark.parametrize('backoff', [0.05, 0.0])
def test_a_look_that_begins_with_an_echo_at_the_rim_backs_off_first(backoff):
    """Held in front of the map's wall, the centre sonar reading 2 cm (an echo at
    most 3.5 cm from the rim, across the cone): the look first backs straight off,
    look_backoff_m here since the reading stays, then turns both ways from there.
    Turning on the spot drifts the centre by millimetres, and in bench-motion a look
    begun 6 mm from the sofa's corner (the estimate 12 cm off) touched it. Off
    (look_backoff_m 0), it turns where it stands."""
    motion = MotionConfig(look_backoff_m=backoff)
    loop = Loop(MotionController(MotionControllerConfig(motion=motion)), Plant(noise=0.0))
    loop.ctrl.set_map(wall_map(2.0))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    loop.run(30.0, until=lambda o: o.cmd[0] == 0.0 and o.request[0] > 0.0)
    loop.sonar['center'] = 0.02                    # the predictive check holds it; look soon
    held_at = loop.plant.x
    loop.run(10.0, until=lambda o: 'look' in o.reasons)
    back = [o for o in loop.log if 'look:back' in o.reasons]
    if backoff:
        assert back and all(o.cmd[0] < 0.0 and o.cmd[1] == 0.0 for o in back)
        assert 0.03 < held_at - loop.plant.x < 0.07, held_at - loop.plant.x
    else:
        assert not back and abs(held_at - loop.plant.x) < 0.01
    loop.run(10.0, until=lambda o: 'look' not in o.reasons)
    turned = [o.cmd[1] for o in loop.log if 'look' in o.reasons]
    assert max(turned) > 0.3 and min(turned) < -0.3
    assert loop.ctrl.collisions == 0


NO_LOOK = MotionControllerConfig(motion=MotionConfig(look_after_s=0.0))


def test_blocked_by_a_sonar_obstacle_after_the_timeout_and_recovers():
    loop = Loop(MotionController(NO_LOOK), sonar=0.03)   # 1.5 cm in front of the rim
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    held = loop.run(2.9)
    assert held.cmd[0] == 0.0 and held.status.startswith('FOLLOWING')
    assert any(r.startswith('obstacle:') for r in held.reasons)
    out = loop.run(0.3)
    assert out.status == 'BLOCKED goal=2.000,0.000'
    assert loop.ctrl.diagnostics()['safety_reasons'].count('obstacle:') >= 1
    loop.sonar = {k: 3.0 for k in loop.sonar}      # taken away: the sonars see past it
    out = loop.run(0.5)
    assert out.status == 'FOLLOWING goal=2.000,0.000' and out.cmd[0] > 0.0


def test_an_obstacle_gone_without_an_echo_holds_only_as_long_as_the_memory():
    """No echo at all proves nothing free (a grazing face returns none), so the safety
    layer's memory of the near echo holds the robot until it expires, then it goes on."""
    loop = Loop(MotionController(NO_LOOK), sonar=0.03)
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    loop.run(1.0)
    loop.sonar = {k: math.inf for k in loop.sonar}
    held = loop.run(0.5)
    assert held.cmd[0] == 0.0 and 'obstacle:memory' in held.reasons
    memory_s = loop.ctrl.config.safety.echo_memory_s
    out = loop.run(memory_s)
    assert out.status == 'FOLLOWING goal=2.000,0.000' and out.cmd[0] > 0.0


def held_beside_a_remembered_face(config):
    """A controller following a path along +x whose left sonar saw a face 4.5 cm off
    at the origin, then turned 20 degrees right of the path: the face lies 60 degrees
    to its left, 1 cm beyond the stop distance (a jamb entering a passage off its
    axis). Returns the output of the next cycle (no sonar sees the face now)."""
    ctrl = MotionController(config)
    ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])

    def cycle(t, pose, left):
        for name, r in (('left', left), ('center', math.inf), ('right', math.inf)):
            ctrl.update_sonar(name, r, t)
        for name in ('left', 'right'):
            ctrl.update_cliff(name, FLOOR, t)
        ctrl.update_imu(t, 0.0)
        return ctrl.step(t, pose, (0.0, 0.0), 0.0, t)

    for k in range(3):                  # each reading waits for the pose of its stamp
        cycle(10.0 + 0.05 * k, (0.0, 0.0, 0.0), 0.045)
    return cycle(10.15, (0.0, 0.0, -0.35), math.inf)


def test_held_by_a_remembered_face_beside_it_turns_away_from_it():
    out = held_beside_a_remembered_face(NO_LOOK)
    assert 'obstacle:memory' in out.reasons and 'memory:steer' in out.reasons
    assert out.cmd[0] == 0.0 and out.cmd[1] < 0.0       # on the spot, away from the face
    # without the steer it creeps on towards the face at the memory's limit
    no_steer = replace(NO_LOOK, predict=replace(NO_LOOK.predict, steer_max_rad=0.0))
    out = held_beside_a_remembered_face(no_steer)
    assert 'obstacle:memory' in out.reasons and 'memory:steer' not in out.reasons
    assert 0.0 < out.cmd[0] < NO_LOOK.predict.steer_speed_m_s


NO_RETREAT = MotionControllerConfig(motion=MotionConfig(
    look_after_s=0.0, standstill_every_s=0.0, drop_retreat_m=0.0))


def read_edge(loop, edge):
    """The cliff sensors (0.11 m ahead, 0.1175 m to each side) read no floor beyond a
    hole's edge across x = edge."""
    p = loop.plant
    for name, side in (('left', 1), ('right', -1)):
        x = p.x + 0.11 * math.cos(p.th) - side * 0.1175 * math.sin(p.th)
        loop.cliff[name] = math.inf if x > edge else FLOOR


def test_held_by_a_drop_it_backs_away_once_then_reports_blocked():
    # a hole's edge at x = 0.5 across the path
    loop = Loop(MotionController(NO_LOOK))
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    edge, xs = 0.5, []
    for _ in range(round(9.0 / DT)):
        read_edge(loop, edge)
        loop.tick()
        xs.append(loop.plant.x)
    xs = np.array(xs)
    assert xs.max() < edge - 0.05                       # the wheels well short of it
    retreat = [o for o in loop.log if o.source == 'retreat']
    assert retreat and all(o.cmd[0] < 0.0 and o.status.startswith('FOLLOWING')
                           for o in retreat)
    assert np.max(np.maximum.accumulate(xs) - xs) >= 0.09   # backed away ~0.1 m, once
    assert loop.ctrl.diagnostics()['drop_retreats'] == 1
    # the path still leads over the edge: held there again, then BLOCKED for the planner
    assert loop.out.status == 'BLOCKED goal=2.000,0.000'
    # off: it stays at the edge (held, BLOCKED) without moving back
    loop = Loop(MotionController(NO_RETREAT))
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    for _ in range(round(9.0 / DT)):
        read_edge(loop, edge)
        loop.tick()
    assert not any(o.source == 'retreat' for o in loop.log)
    assert all(o.cmd[0] >= 0.0 for o in loop.log)


def test_facing_a_drop_with_a_path_back_it_backs_off_and_turns_away():
    # both cliff sensors over a hole's edge ahead (x = 0.5) and the new path leading
    # back: the PID asks for a turn on the spot, which swings a sensor forward over the
    # edge whichever way, so the safety layer refuses it; the retreat makes room
    def run(config):
        loop = Loop(MotionController(config), Plant(pose=(0.42, 0.0, 0.0)))
        loop.ctrl.set_path([(0.42, 0.0), (-1.0, 0.0)])
        for _ in range(round(12.0 / DT)):
            read_edge(loop, 0.5)
            loop.tick()
        return loop

    loop = run(NO_LOOK)
    assert any(o.source == 'retreat' for o in loop.log)
    assert loop.plant.x < -0.5                          # turned round and went
    # without the retreat it stays at the edge
    loop = run(NO_RETREAT)
    assert loop.plant.x > 0.3


# --- collisions and the back-off ----------------------------------------------------------

def drive_into_wall(loop, goal=(3.0, 0.0)):
    loop.ctrl.set_path([(0.0, 0.0), goal])
    return loop.run(10.0, until=lambda o: o.collision_point is not None)


SEED_ONLY = MotionControllerConfig(impact=ImpactConfig(enabled=False))


def test_a_stall_is_a_collision_then_a_bounded_back_off_and_a_wait_for_a_plan():
    # a low obstacle the sonars miss, stalling the wheels: the seed's detector alone
    loop = Loop(MotionController(SEED_ONLY), Plant(wall_x=1.0))
    out = drive_into_wall(loop)
    assert out.collision_kind == 'stall'
    assert out.status == 'COLLISION goal=3.000,0.000 count=1' and out.state == BACKING_OFF
    x, y, th = loop.pose                            # the pose the cycle saw
    assert out.collision_point == pytest.approx((x + RADIUS * math.cos(th),
                                                 y + RADIUS * math.sin(th)), abs=1e-9)
    assert out.cmd == (pytest.approx(-0.08), 0.0) and out.source == 'backoff'
    assert out.request == (pytest.approx(-0.08), 0.0)
    start = loop.plant.x
    loop.run(3.0, until=lambda o: o.state == WAITING_REPLAN)
    assert loop.out.status == 'COLLISION goal=3.000,0.000 count=1'
    backed = start - loop.plant.x
    assert 0.09 < backed < 0.14, backed             # 10 cm by the pose, plus the lag
    assert loop.run(1.0).cmd == (0.0, 0.0)          # waits, still
    # the planner's new plan (same goal): follow it, the count stays
    loop.ctrl.set_path([(loop.plant.x, 0.0), (3.0, 0.0)])
    assert loop.tick().status == 'FOLLOWING goal=3.000,0.000'
    out = loop.run(10.0, until=lambda o: o.collision_point is not None)
    assert out.status == 'COLLISION goal=3.000,0.000 count=2'
    loop.run(3.0, until=lambda o: o.state == WAITING_REPLAN)
    loop.ctrl.set_path([(loop.plant.x, 0.0), (3.0, 0.0)])
    loop.run(10.0, until=lambda o: o.collision_point is not None)
    out = loop.run(3.0, until=lambda o: o.state == FAILED)   # backs off, then gives up
    assert out.status == 'FAILED goal=3.000,0.000 reason=collisions'
    assert loop.plant.x < 1.0 - RADIUS - 0.09
    assert loop.ctrl.collisions == 3 and loop.run(0.5).cmd == (0.0, 0.0)
    # a new attempt (even at the same goal) starts counting again
    loop.ctrl.set_path([(loop.plant.x, 0.0), (3.0, 0.0)])
    out = loop.run(10.0, until=lambda o: o.collision_point is not None)
    assert out.status == 'COLLISION goal=3.000,0.000 count=1'


def test_back_off_is_bounded_in_time_and_a_plan_during_it_waits_for_its_end():
    loop = Loop(plant=Plant(wall_x=1.0))
    drive_into_wall(loop)
    t0 = loop.t
    loop.sonar = {k: 0.0 for k in loop.sonar}     # irrelevant to reverse ...
    loop.cliff = {'left': math.inf, 'right': FLOOR}   # ... a drop does not stop it either
    loop.ctrl.set_path([(0.0, 0.0), (0.0, 1.0)])  # the new plan arrives early
    assert loop.tick().state == BACKING_OFF
    loop.run(5.0, until=lambda o: o.state != BACKING_OFF)
    assert loop.out.state == FOLLOWING and loop.out.status == 'FOLLOWING goal=0.000,1.000'
    assert loop.ctrl.goal_collisions == 0         # another goal: counted afresh
    assert loop.t - t0 < 2.0                      # 10 cm at 0.08 m/s
    # a robot that cannot move back: the time bound ends the back-off
    loop = Loop(plant=Plant(wall_x=1.0))
    drive_into_wall(loop)
    t0 = loop.t
    frozen = loop.plant.pose
    for _ in range(100):
        loop.tick(pose=frozen)
        if loop.out.state != BACKING_OFF:
            break
    assert loop.out.state == WAITING_REPLAN
    assert loop.t - t0 == pytest.approx(MotionConfig().backoff_timeout_s, abs=0.06)


def test_no_new_plan_after_a_collision_fails_the_goal():
    loop = Loop(plant=Plant(wall_x=1.0))
    drive_into_wall(loop)
    loop.run(3.0, until=lambda o: o.state == WAITING_REPLAN)
    t0 = loop.t
    out = loop.run(6.0, until=lambda o: o.state == FAILED)
    assert out.status == 'FAILED goal=3.000,0.000 reason=no_replan'
    assert loop.t - t0 == pytest.approx(MotionConfig().replan_timeout_s, abs=0.06)


def test_a_collision_while_idle_is_reported_without_moving_by_itself():
    loop = Loop(plant=Plant(wall_x=1.0))
    for _ in range(200):                          # teleop pushes into the obstacle
        loop.ctrl.external_command(0.15, 0.0, loop.t)
        if loop.tick().collision_point is not None:
            break
    assert loop.out.collision_point is not None and loop.out.status == 'IDLE'
    assert loop.ctrl.collisions == 1 and loop.ctrl.goal_collisions == 0
    assert loop.run(0.6).cmd == (0.0, 0.0)        # no back-off of its own


# --- slip: the accelerometer sees what the encoders cannot --------------------------------

def test_a_slipping_stall_is_missed_by_the_encoders_and_seen_by_the_accelerometer():
    off = MotionControllerConfig(impact=ImpactConfig(enabled=False))
    loop = Loop(MotionController(off), Plant(wall_x=1.0, slip=True))
    drive_into_wall(loop)
    assert loop.out.collision_point is None and loop.plant.contact
    assert loop.ctrl.collisions == 0              # 10 s, most of them against the wall
    assert loop.out.status.startswith('FOLLOWING') and loop.plant.wl > 0.1
    for speed in (0.06, 0.30):
        cfg = replace(MotionControllerConfig(),
                      position=replace(MotionControllerConfig().position,
                                       speed_limit_m_s=speed))
        loop = Loop(MotionController(cfg), Plant(wall_x=1.0, slip=True, seed=3))
        loop.ctrl.set_path([(0.0, 0.0), (3.0, 0.0)])
        t_contact = None
        for _ in range(400):
            out = loop.tick()
            if loop.plant.contact and t_contact is None:
                t_contact = loop.t
            if out.collision_point is not None:
                break
        assert out.collision_kind == 'impact', speed
        assert t_contact is not None and loop.t - t_contact <= 0.45, speed
        assert out.status == 'COLLISION goal=3.000,0.000 count=1'
        assert loop.ctrl.collisions == 1 and loop.ctrl.collision_kinds['impact'] == 1


def test_the_ukf_velocity_follows_slipping_wheels():
    """The measurement behind not using /odometry/filtered's twist: the localization
    core fed a stall in which the wheels keep turning (encoders at 0.1 m/s, the body
    still, the accelerometer showing the impact) reports the wheels' speed again
    within a fraction of a second."""
    loc_mod = pytest.importorskip('robovac_localization.localizer')
    from robovac_localization.models import LocalizationConfig
    loc = loc_mod.Localizer(LocalizationConfig(), 'double')
    rng = np.random.default_rng(0)
    angle, v_body, v_wheel, r = 0.0, 0.0, 0.1, 0.035
    ukf_v = []
    for k in range(121):
        t = k * DT
        prev = v_body
        v_body = 0.0 if t >= 4.0 else min(0.1, t)       # stalls at t = 4 s
        angle += v_wheel * DT / r if t > 0.1 else 0.0
        ticks = math.floor(angle * 20 / (2 * math.pi))  # 20 slots per turn
        pos = ticks * 2 * math.pi / 20
        accel = (v_body - prev) / DT + 0.5 + 0.05 * rng.standard_normal()   # driven
        loc.step(loc_mod.Sample(t, (accel, 0.01 * rng.standard_normal()), (pos, pos)))
        ukf_v.append(float(loc.estimate[3]))
    after = np.array(ukf_v[round(4.5 / DT):])             # 0.5 s after the stall and on
    assert after.mean() > 0.05, after.mean()              # it believes the wheels


def test_impact_detector_ignores_starts_stops_turns_and_noise():
    rng_loop = Loop(plant=Plant(seed=7, noise=0.05))
    rng_loop.ctrl.set_path([(0, 0), (1.5, 0), (1.5, 1.0), (0.3, 1.2), (0.0, 0.0)])
    rng_loop.run(40.0, until=lambda o: o.state == REACHED)
    assert rng_loop.out.state == REACHED
    for goal in ((1.0, 0.5), (0.0, 0.0), (0.5, -0.5)):  # stop and go
        rng_loop.ctrl.set_path([goal])
        rng_loop.run(20.0, until=lambda o: o.state == REACHED)
    for _ in range(3):                                   # teleop: hard starts and stops
        for _ in range(20):
            rng_loop.ctrl.external_command(0.3, 0.0, rng_loop.t)
            rng_loop.tick()
        rng_loop.run(1.0)
    assert rng_loop.ctrl.collisions == 0 and rng_loop.ctrl.impact.impacts == 0


def test_a_bump_that_slows_the_body_for_a_moment_is_no_impact():
    # A rug edge: 0.2 m/s, the body loses 40 % of it over 0.15 s, then catches up.
    det = ImpactDetector(ImpactConfig())
    accel = [0.5] * 40
    accel[20:23] = [0.5 - 0.53] * 3                     # -0.08 m/s over three ticks
    accel[24:27] = [0.5 + 0.53] * 3                     # and back
    hits = []
    for k in range(40):
        det.record_command(k * DT, 0.2)
        det.add_sample(k * DT, accel[k])
        hits.append(det.process(k * DT))
    assert not any(hits)
    wall = ImpactDetector(ImpactConfig())               # the same drop that stays: a wall
    accel = [0.5] * 20 + [0.5 - 0.53] * 3 + [0.5 - 2.0] * 2 + [0.5] * 15
    hits = []
    for k in range(40):
        wall.record_command(k * DT, 0.2)
        wall.add_sample(k * DT, accel[k])
        hits.append(wall.process(k * DT))
    assert sum(hits) == 1


def test_impact_samples_are_judged_by_stamp_whatever_the_arrival_order():
    def run(imu_first):
        det = ImpactDetector(ImpactConfig())
        hits = []
        accel = [0.5] * 30
        accel[20] = -3.5                # the impact: 4 below level, 0.2 m/s lost in a tick
        for k in range(30):
            t = k * DT
            if imu_first:
                det.add_sample(t, accel[k])
                hits.append(det.process(t))
                det.record_command(t, 0.2)
            else:
                hits.append(det.process(t))
                det.record_command(t, 0.2)
                det.add_sample(t, accel[k])
        hits.append(det.process(30 * DT))
        return hits
    first, late = run(True), run(False)
    assert sum(first) == sum(late) == 1
    assert first.index(True) == 26 and late.index(True) == 27   # confirmed 6 samples on


# --- robustness, configuration, cost --------------------------------------------------------

def test_bad_clocks_and_bad_numbers_never_raise():
    loop = Loop()
    loop.ctrl.set_path([(2.0, 0.0)])
    loop.run(0.5)
    ctrl, t = loop.ctrl, loop.t
    for now in (t, t - 1.0, t + 100.0, math.nan):         # same stamp, backwards, a jump
        out = ctrl.step(now, loop.plant.pose, (0.1, 0.1), 0.0)
        assert all(math.isfinite(d) and -1 <= d <= 1 for d in out.duty)
    assert ctrl.dt_anomalies >= 2
    for pose, wheels, gyro in (((math.nan, 0, 0), (0.1, 0.1), 0.0), ((0, 0, 0), (math.nan, 0.1),
                               math.inf), ('bad', None, 'x'), ((0, 0), (0.1,), None)):
        t += DT
        loop.feed_sensors()
        out = ctrl.step(t, pose, wheels, gyro)
        assert all(math.isfinite(d) for d in out.duty)
    ctrl.update_imu(math.nan, 1.0)
    ctrl.update_imu(t, 'x')
    ctrl.update_sonar('center', math.nan, t)              # NaN: an object at min range
    with pytest.raises(PlanningConfigError):
        ctrl.update_sonar('rear', 1.0, t)
    with pytest.raises(PlanningConfigError):
        ctrl.set_map('not a map')


def test_configuration_is_validated():
    for bad in (lambda: MotionConfig(cmd_vel_timeout_s=0.0),
                lambda: MotionConfig(max_collisions=0),
                lambda: MotionConfig(backoff_speed_m_s=math.nan),
                lambda: MotionConfig(nominal_period_s=0.5, max_dt_s=0.1),
                lambda: ImpactConfig(baseline_samples=0),
                lambda: ImpactConfig(enabled=1),
                lambda: PredictConfig(min_time_s=2.0),
                lambda: PredictConfig(passage_margin_m=0.03),
                lambda: PredictConfig(passage_margin_m=-0.01),
                lambda: PredictConfig(steer_max_rad=-0.1),
                lambda: PredictConfig(steer_step_rad=0.0),
                lambda: MotionControllerConfig(motion=MotionConfig(backoff_speed_m_s=0.2)),
                lambda: MotionControllerConfig(impact=None),
                lambda: MotionController('config')):
        with pytest.raises(PlanningConfigError):
            bad()


def test_held_beside_a_wall_it_turns_to_the_way_out_and_leaves():
    # Inside the inflated zone, 3 cm from a mapped wall ahead, with the next waypoint
    # beside the wall and then away from it: the predictive check holds the forward
    # motion but not the turn, so the robot turns, drives off and reaches the goal
    # (before: both were scaled to zero and the robot stayed held, BLOCKED for ever).
    wall_x = 2.0
    start = (wall_x - RADIUS - 0.03, 0.0, 0.0)
    loop = Loop(plant=Plant(pose=start))
    loop.ctrl.set_map(wall_map(wall_x))
    loop.ctrl.set_path([(start[0], 0.0), (start[0] - 0.05, 0.6), (1.0, 1.0)])
    out = loop.run(20.0, until=lambda o: o.state == REACHED)
    assert out.state == REACHED
    assert math.dist(loop.plant.pose[:2], (1.0, 1.0)) < 0.05


def test_the_turn_is_kept_when_the_forward_motion_is_held():
    wall_x = 2.0
    pose = (wall_x - RADIUS - 0.01, 0.0, 0.0)         # facing the wall, 1 cm off it
    loop = Loop(plant=Plant(pose=pose))
    loop.ctrl.set_map(wall_map(wall_x))
    # ahead-left, 35 degrees off (within rotate_in_place_rad the PID asks to move)
    loop.ctrl.set_path([(pose[0] + 0.3, 0.21)])
    loop.tick()
    loop.tick()
    v, w = loop.out.cmd
    assert abs(v) < 0.01                               # held ...
    assert w > 0.1                                     # ... but turning
    assert any(r.startswith('predict:') for r in loop.out.reasons)


def standstills(loop, min_s):
    """(start, end) of every stretch of at least min_s with both wheels stopped."""
    out, since = [], None
    for k, o in enumerate(loop.log):
        still = 'pause:standstill' in o.reasons or o.cmd == (0.0, 0.0)
        t = 10.0 + (k + 1) * DT
        if still and since is None:
            since = t
        elif not still and since is not None:
            if t - since >= min_s:
                out.append((since, t))
            since = None
    return out


def test_it_pauses_to_stand_still_every_so_often_and_still_reaches_the_goal():
    """The gyro bias is pinned only standing still (UKF's zero-rate update): moving
    longer than standstill_every_s, the controller holds still for standstill_pause_s
    with the wheels stopped, without winding up the PID, then goes on."""
    path = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.5), (0.0, 1.5), (0.0, 0.3)]
    loop = Loop()
    loop.ctrl.set_path(path)
    out = loop.run(60.0, until=lambda o: o.state == REACHED)
    assert out.state == REACHED
    assert math.hypot(loop.plant.x - 0.0, loop.plant.y - 0.3) < 0.05
    held = [o for o in loop.log if 'pause:standstill' in o.reasons]
    assert held and all(o.cmd == (0.0, 0.0) for o in held)
    # the motors brake for at most two cycles of a pause, then hold no torque
    braking = [k for k, o in enumerate(loop.log)
               if 'pause:standstill' in o.reasons and o.duty != (0.0, 0.0)]
    assert all('pause:standstill' not in loop.log[k - 2].reasons for k in braking)
    assert loop.ctrl.pauses >= 2
    motion = loop.ctrl.config.motion
    # the wheels really stopped for the pause's length, and no stretch of motion
    # between standstills lasted much over 1.5 x standstill_every_s
    stops = standstills(loop, motion.standstill_pause_s)
    assert len(stops) >= loop.ctrl.pauses
    ends = [10.0] + [b for _a, b in stops]
    starts = [a for a, _b in stops] + [loop.t]
    assert max(s - e for e, s in zip(ends, starts)) <= 1.5 * motion.standstill_every_s + 1.0
    # switched off: the same path with no pause, and sooner
    off = Loop(MotionController(MotionControllerConfig(
        motion=MotionConfig(standstill_every_s=0.0))))
    off.ctrl.set_path(path)
    out = off.run(60.0, until=lambda o: o.state == REACHED)
    assert out.state == REACHED and off.ctrl.pauses == 0
    assert not any('pause:standstill' in o.reasons for o in off.log)
    assert off.t < loop.t


def test_a_pause_ends_even_if_the_wheels_never_read_stopped():
    # an encoder that always reads a creep: the pause gives up after 3 x its length
    loop = Loop(MotionController(MotionControllerConfig(
        motion=MotionConfig(standstill_every_s=2.0))))
    loop.ctrl.set_path([(0.0, 0.0), (6.0, 0.0)])
    for _ in range(400):
        loop.t = round(loop.t + DT, 9)
        loop.feed_sensors()
        p = loop.plant
        out = loop.ctrl.step(loop.t, p.pose, (p.wl + 0.01, p.wr + 0.01), p.w)
        p.step(out.duty)
    assert loop.ctrl.pauses >= 2 and loop.plant.x > 1.0


def impacts(accel, pitch_rates, speed, config=ImpactConfig()):
    """Impacts an ImpactDetector confirms on these samples (one per DT) under a steady
    command of ``speed``."""
    det = ImpactDetector(config)
    hits = 0
    for k, (a, rate) in enumerate(zip(accel, pitch_rates)):
        det.record_command(k * DT, speed)
        det.add_sample(k * DT, a, rate)
        hits += det.process(k * DT)
    return hits


def test_a_tilt_is_no_impact_but_the_same_drop_without_one_is():
    """A caster climbing a sill tilts the nose down: the accelerometer's forward axis loses
    g sin(tilt) of gravity, which reads as a deceleration (the living room's 8 mm bump:
    4.6 degrees in 0.1 s, -0.8 m/s^2, confirmed as an impact before the pitch was
    counted). The gyro's y axis sees the tilt, so the drop it explains is no impact;
    the same readings with a still gyro are one."""
    tilt = math.radians(4.6)
    drop = GRAVITY_M_S2 * math.sin(tilt)
    accel = [0.5] * 20 + [0.5 - drop] * 20          # the tilt stays while the caster climbs
    rate = [0.0] * 40
    rate[19] = rate[20] = tilt / (2 * DT)           # nose down over two samples
    accel[19] = 0.5 - drop / 2
    assert impacts(accel, rate, 0.2) == 0
    assert impacts(accel, [0.0] * 40, 0.2) == 1
    # NaN pitch rates count as none
    assert impacts(accel, [math.nan] * 40, 0.2) == 1


def gap_map():
    """4 x 3 m at 5 cm: a wall at x 1.95 .. 2.05 with a 0.40 m gap at y 1.30 .. 1.70 (a
    0.33 m robot keeps 3.5 cm a side on its axis)."""
    occ = np.zeros((60, 80), np.int8)
    occ[:, 39:41] = OCCUPIED
    occ[26:34, 39:41] = 0
    return occ, inflate(occ, GridGeometry(0.05, 0.0, 0.0))


def jamb_rim(x, y):
    """The true rim's clearance to the gap world's wall (its two jambs)."""
    dx = max(1.95 - x, 0.0, x - 2.05)
    south, north = max(y - 1.30, 0.0), max(1.70 - y, 0.0)
    return min(math.hypot(dx, south), math.hypot(dx, north)) - RADIUS


def cross_the_gap(crossing: CrossingConfig, drift=0.05, predict=PredictConfig(),
                  start=(0.9, 0.9, 0.6), sent_back=False):
    """The robot crosses the gap on the planner's straightened path from ``start`` (the
    estimate's pose) while its estimate is ``drift`` to the left (+y) of the truth; its
    side sonars see the jambs from the true pose (jamb_sonar: ray cast, nearest echo
    inside the cone), the centre sonar nothing. ``sent_back``: a line-up has sent the
    robot back to measure this gap before. Returns the true track (t, x, y, theta) and
    the controller."""
    occ, cs = gap_map()
    path = straight_through_throats(np.array([start[:2], [3.0, 2.1]]), cs.cost,
                                    occ >= OCCUPIED, cs.geometry,
                                    cs.config.inflation_radius_m, lead_m=(0.35, 0.2))
    # no echo memory: its points, spread across the middle of each cone, are not where
    # a jamb's corner at a cone's edge is, and they hold a robot 5 cm off the axis
    # (test_safety has the memory); this is about steering through the middle
    ctrl = MotionController(MotionControllerConfig(
        crossing=crossing, motion=MotionConfig(standstill_every_s=0.0),
        safety=SafetyConfig(echo_memory_s=0.0), predict=predict))
    ctrl.set_map(cs)
    loop = Loop(ctrl=ctrl, plant=Plant(pose=(start[0], start[1] - drift, start[2])))
    sonars = ctrl.config.safety.sonars
    track = []

    def feed():
        p = loop.plant
        # each sonar ranges at the sim's ~3.3 Hz (the HC-SR04's 60 ms cycle, three in
        # turn): a range every 50 ms tick gave the jamb fix six times the readings
        if round(loop.t / DT) % 6 == 0:
            ranges = side_sonar_ranges((p.x, p.y, p.th), sonars)
            for name in sonars:
                ctrl.update_sonar(name, ranges.get(name, math.inf), loop.t)
        for name in ('left', 'right'):
            ctrl.update_cliff(name, FLOOR, loop.t)

    loop.feed_sensors = feed
    loop.tick(pose=start)
    if sent_back:
        ctrl.jambs.set_throat(first_throat(path, cs))
        ctrl.jambs.sent_back = True
    ctrl.set_path(path)
    for _ in range(round(40.0 / DT)):
        p = loop.plant
        out = loop.tick(pose=(p.x, p.y + drift, p.th))
        track.append((loop.t, p.x, p.y, p.th))
        if out.state == REACHED:
            break
    return np.array(track), ctrl


def test_a_drifted_estimate_crosses_a_narrow_gap_in_its_middle_by_the_jambs():
    """The estimate 5 cm off laterally, in a gap that leaves 3.5 cm a side: steering the
    estimate through the map's middle takes the rim onto a jamb; lined up on the axis
    first and fixed against the jambs the side sonars see, the robot crosses within
    1.5 cm of the true middle (crossing.py)."""
    track, ctrl = cross_the_gap(CrossingConfig())
    assert ctrl.mode == REACHED and ctrl.jambs.fits > 0 and ctrl.approaches == 1
    inside = (track[:, 1] > 1.9) & (track[:, 1] < 2.1)
    assert np.abs(track[inside, 2] - 1.5).max() < 0.015
    assert min(jamb_rim(x, y) for _, x, y, _ in track) > 0.02
    # it stopped by the line-up point, 0.35 m out, and entered straight
    x, y = track[:, 1], track[:, 2]
    stopped = np.flatnonzero((np.abs(x - 1.65) < 0.03) & (np.abs(y - 1.45) < 0.03)
                             & (np.hypot(*np.gradient(track[:, 1:3], axis=0).T) < 1e-4))
    assert len(stopped)
    # at the sonars' real rate the fit comes some 0.2 m out, and the last of the 5 cm it
    # takes out is steered in the mouth: in at 0.17 rad, where a disc keeps 2.4 of the
    # 3.5 cm a side (with a range every 50 ms tick, as this test fed them before, the
    # fit came at the line-up point and the robot entered within 0.1 rad)
    assert np.abs(np.remainder(track[inside, 3] + math.pi, math.tau) - math.pi).max() < 0.2
    # and slow from there: the side sonars see each corner several times
    x = track[:, 1]
    assert np.diff(x)[(x[1:] > 1.7) & (x[1:] < 1.85)].max() <= 0.125 * DT
    # without the crossing behaviour the same drift takes the rim onto the jamb (at full
    # speed: the caution speed alone lets the side sonars stop it 2 cm short, held)
    plain, ctrl = cross_the_gap(CrossingConfig(enabled=False),
                                predict=PredictConfig(caution_margin_m=0.0))
    assert ctrl.approaches == 0
    assert min(jamb_rim(x, y) for _, x, y, _ in plain) < 0.0


def test_from_the_mouth_with_the_jambs_unmeasured_it_goes_back_to_measure_them():
    """A plan from the gap's mouth, 0.22 m before its middle (where a probe's look
    leaves the robot), with the estimate 5 cm off: the robot goes back to the line-up
    point, comes in measuring the jambs, and crosses within 1.5 cm of the true middle.
    Sent back for this gap once already, it enters from where it stands, and the
    drift takes the rim onto the jamb (bench-motion motion_passages seed 1, dbc0b30,
    the estimate 9 cm off after a probe's look)."""
    start = (1.78, 1.5, 0.0)
    track, ctrl = cross_the_gap(CrossingConfig(), start=start)
    assert ctrl.mode == REACHED and ctrl.jambs.fits > 0
    assert track[:, 1].min() < 1.67                 # back at the line-up point, 1.65
    inside = (track[:, 1] > 1.9) & (track[:, 1] < 2.1)
    assert np.abs(track[inside, 2] - 1.5).max() < 0.015
    assert min(jamb_rim(x, y) for _, x, y, _ in track) > 0.02
    plain, ctrl = cross_the_gap(CrossingConfig(), start=start, sent_back=True)
    assert ctrl.jambs.fits == 0 and plain[:, 1].min() > 1.7
    assert min(jamb_rim(x, y) for _, x, y, _ in plain) < 0.005


def test_held_in_front_of_a_closed_gap_it_looks_both_ways_then_carries_on():
    """Held by the map in front of a gap it believes closed, the robot turns
    look_angle_rad each way on the spot, standing look_dwell_s at each side, and comes
    back to its heading (its sonar cones then sweep the gap's edges); it looks once per
    place, and follows again as soon as the map opens."""
    loop = Loop()
    loop.ctrl.set_map(wall_map(2.0))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    loop.run(40.0, until=lambda o: 'look' in o.reasons)
    assert loop.ctrl.looks == 1
    base = loop.plant.th
    headings = []
    while 'look' in loop.tick().reasons:
        headings.append(loop.plant.th)
    angle = MotionConfig().look_angle_rad
    assert max(headings) - base == pytest.approx(angle, abs=0.08)
    assert base - min(headings) == pytest.approx(angle, abs=0.08)
    assert abs(loop.plant.th - base) < 0.08
    assert len(headings) * DT < 8.0
    loop.run(6.0)
    assert loop.ctrl.looks == 1                     # not again from the same place
    loop.ctrl.set_map(wall_map(2.8))                # the look opened the map
    out = loop.run(1.0)
    assert out.status == 'FOLLOWING goal=2.500,0.000' and out.cmd[0] > 0.0


def test_a_rocking_body_does_not_teach_the_running_level():
    """Crossing a sill's far edge the nose dips: the gyro's y axis sees it a sample
    before the accelerometer does, so the corrected reading overshoots while the body
    rocks. Learnt into the running level, that overshoot makes the ordinary readings
    after it look like lost speed (bench-motion's living room: 0.4 m/s^2 of level, an
    impact with the body still at 0.28 m/s). Rocking samples stay out of the level;
    with the rule off (a rocking rate no sample reaches) the same readings are an
    impact, and a real stop after the rocking still is one."""
    tilt = math.radians(3.8)
    rate = [0.0] * 40
    rate[20] = rate[21] = tilt / (2 * DT)
    lean = GRAVITY_M_S2 * math.sin(tilt)        # what the tilt takes off the reading
    accel = [0.1] * 40
    accel[20] = 0.1                             # the reading lags the gyro a sample
    accel[21] = 0.1 - lean / 2
    accel[22] = 0.1 - lean - 0.7                # the dip's jolt
    for k in range(23, 40):
        accel[k] = 0.1 - lean - 0.25            # then a little slower, not stopped
    assert impacts(accel, rate, 0.28) == 0
    assert impacts(accel, rate, 0.28, ImpactConfig(rocking_rate_rad_s=100.0)) == 1
    stopped = accel[:23] + [0.1 - lean - 4.0] + [0.1 - lean] * 16   # a wall after it
    assert impacts(stopped, rate, 0.28) == 1


def blocks_map(*blocks, size=(3.0, 4.0), res=0.01, value=OCCUPIED):
    """A map with the rectangles (x0, x1, y0, y1) at ``value`` (occupied), origin
    (0, -2); 1 cm cells, so that the clearances below are the blocks' to within
    millimetres."""
    occ = np.zeros((round(size[1] / res), round(size[0] / res)), np.int8)
    for x0, x1, y0, y1 in blocks:
        occ[round((y0 + 2.0) / res):round((y1 + 2.0) / res), round(x0 / res):round(x1 / res)] \
            = value
    return inflate(occ, GridGeometry(res, 0.0, -size[1] / 2))


def closest_pass(loop, blocks, seconds):
    """Run until the goal is reached or BLOCKED; the least true rim clearance to the
    blocks on the way."""
    closest = math.inf
    for _ in range(round(seconds / DT)):
        out = loop.tick()
        x, y = loop.plant.x, loop.plant.y
        closest = min([closest] + [math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))
                                   - RADIUS for x0, x1, y0, y1 in blocks])
        if loop.ctrl.mode == REACHED or out.status.startswith('BLOCKED'):
            break
    return closest


@pytest.mark.parametrize('comfort', [True, False])
def test_it_keeps_a_comfort_margin_off_what_the_map_finds_beside_its_plan(comfort):
    """A block mapped after the plan was made, 3.5 cm from the robot's rim as it would
    pass: with the comfort margin (5 cm) the predictive check holds the robot short of
    it; with the plain 2 cm margin it drives past at 3.5 cm, which is less than the
    map's cells and the estimate's drift can vouch for."""
    block = (1.0, 1.5, 0.2, 1.0)
    predict = PredictConfig() if comfort else PredictConfig(comfort_margin_m=0.02)
    loop = Loop(MotionController(MotionControllerConfig(predict=predict, motion=NO_LOOK.motion)))
    loop.ctrl.set_map(blocks_map())
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    loop.run(2.0)                                   # the plan met an empty map
    loop.ctrl.set_map(blocks_map(block))
    closest = closest_pass(loop, [block], 30.0)
    if comfort:
        assert loop.out.status.startswith('BLOCKED') and loop.plant.x < 1.0
        assert closest > 0.045, closest
    else:
        assert loop.ctrl.mode == REACHED and 0.02 < closest < 0.04, closest
    assert loop.ctrl.collisions == 0


def speeds_by_rim_gap(loop, block, seconds):
    """Run until the goal is reached; (true rim gap to the block, forward speed) each
    cycle."""
    x0, x1, y0, y1 = block
    trace = []
    for _ in range(round(seconds / DT)):
        loop.tick()
        x, y = loop.plant.x, loop.plant.y
        gap = math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)) - RADIUS
        trace.append((gap, loop.plant.v))
        if loop.ctrl.mode == REACHED:
            break
    return trace


@pytest.mark.parametrize('caution', [True, False])
def test_it_passes_what_the_map_is_unsure_of_at_the_caution_speed(caution):
    """A table leg the map holds at 45 % (echoed, not confirmed: not inflated, so the
    plan may pass it by 3.5 cm): with the caution speed the robot closes in on it at
    no more than 0.12 m/s, so that a sonar that sees the leg only at the last moment
    still has room to stop it; without, it passes at full speed. Away from it, and
    leaving it behind, full speed either way."""
    leg = (1.2, 1.25, 0.2, 0.25)
    predict = PredictConfig() if caution else PredictConfig(caution_margin_m=0.0)
    loop = Loop(MotionController(MotionControllerConfig(predict=predict, motion=NO_LOOK.motion)))
    loop.ctrl.set_map(blocks_map(leg, value=45))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    trace = speeds_by_rim_gap(loop, leg, 40.0)
    assert loop.ctrl.mode == REACHED and loop.ctrl.collisions == 0
    closest = min(gap for gap, _ in trace)
    assert 0.03 < closest < 0.04, closest
    approach = trace[:[gap for gap, _ in trace].index(closest) + 1]
    near = max(v for gap, v in approach if closest + 0.003 < gap < 0.05)
    far = max(v for gap, v in trace if gap > 0.4)
    assert far > 0.25, far
    if caution:
        assert near < PredictConfig().caution_speed_m_s + 0.01, near
        assert any('caution' in out.reasons for out in loop.log)
    else:
        assert near > 0.25, near


def test_along_a_wall_the_map_is_unsure_of_it_keeps_its_speed():
    """Running parallel to an unsure wall 4 cm from the rim brings the rim no nearer
    to it: no caution, full speed."""
    wall = (0.0, 3.0, 0.205, 0.3)
    loop = Loop(MotionController(MotionControllerConfig(motion=NO_LOOK.motion)))
    loop.ctrl.set_map(blocks_map(wall, value=45))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    trace = speeds_by_rim_gap(loop, wall, 40.0)
    assert loop.ctrl.mode == REACHED
    assert max(v for _, v in trace) > 0.25
    assert not any('caution' in out.reasons for out in loop.log)


def test_through_a_passage_the_plan_threads_it_keeps_the_plan_s_own_margin():
    """The same 3.5 cm on both sides, but mapped before the plan was made (a passage
    0.40 m wide for the 0.33 m robot): the plan threads it on purpose, so the margin
    there is the plan's own clearance less 1 cm, and the robot goes through."""
    blocks = [(1.0, 1.5, 0.2, 1.0), (1.0, 1.5, -1.0, -0.2)]
    loop = Loop(MotionController(MotionControllerConfig(motion=NO_LOOK.motion)))
    loop.ctrl.set_map(blocks_map(*blocks))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    closest = closest_pass(loop, blocks, 40.0)
    assert loop.ctrl.mode == REACHED, loop.out.status
    assert 0.02 < closest < 0.04, closest
    assert loop.ctrl.collisions == 0


@pytest.mark.parametrize('steer', [True, False])
def test_in_the_mouth_of_a_passage_heading_at_a_jamb_it_steers_along_and_out(steer):
    """The mouth of a passage 0.37 m wide in the map (2 cm of rim either side), a wall
    0.1 m thick, and a path that leaves it obliquely towards its goal: facing along
    the path, every step forward takes the rim nearer the south jamb than the 2 cm
    margin. The robot turns to a heading it can creep along, leaves the passage and
    reaches the goal, its rim never nearer the jambs than 8 mm (it starts 2 cm off the
    blocks, 1.5 cm in the map's cells, and a rim already inside the margin may run
    along getting 5 mm closer); without the steer it is held there (BLOCKED), as in
    bench-motion motion_passages seed 1 at a97030a."""
    blocks = [(1.0, 1.1, 0.185, 1.0), (1.0, 1.1, -1.0, -0.185)]
    heading = math.atan2(-0.3, 1.0)
    predict = PredictConfig() if steer else PredictConfig(steer_max_rad=0.0)
    loop = Loop(MotionController(MotionControllerConfig(predict=predict, motion=NO_LOOK.motion)),
                Plant(pose=(1.0, 0.0, heading), noise=0.0))
    loop.ctrl.set_map(blocks_map(*blocks))
    loop.ctrl.set_path([(1.0, 0.0), (2.0, -0.3)])
    closest = closest_pass(loop, blocks, 30.0)
    if steer:
        assert loop.ctrl.mode == REACHED, loop.out.status
        assert closest > 0.008, closest
        assert any('predict:steer' in out.reasons for out in loop.log)
    else:
        assert loop.out.status.startswith('BLOCKED') and loop.plant.x < 1.05, loop.plant.x
    assert loop.ctrl.collisions == 0


def test_a_plan_across_a_mapped_wall_stops_the_comfort_margin_short_of_it():
    """A plan across cells the map holds occupied (a probe, or a wall mapped across the
    path) threads no passage: its points inside the wall do not lower the predictive
    check's margin, so the robot stops comfort_margin_m (5 cm) short of the wall, and
    its looks on the spot (whose turns drift the centre by millimetres) start there,
    not 2 cm from it. In bench-motion the robot probing the pen stopped 2 cm from its
    corner and the looks took the rim to 5.5 mm. The robot is held (and looks) once
    the check has slowed it below blocked_speed_m_s, about 7 cm before the margin:
    0.118 m from the wall here, 0.087 m when the approach relaxed the margin to 2.5 cm."""
    loop = Loop()
    loop.ctrl.set_map(wall_map(2.0))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    loop.run(30.0, until=lambda o: 'look' in o.reasons)
    rim_gap = 2.0 - (loop.plant.x + RADIUS)
    assert PredictConfig().comfort_margin_m + 0.05 < rim_gap < 0.15, rim_gap


@pytest.mark.parametrize('reach', [0.2, 0.6])
def test_on_its_way_to_a_crossing_it_passes_what_the_plan_passes_then_stops_short(reach):
    """A probe plan runs past a cell mapped 4 cm from the rim (a jamb's arc, as the map
    drew it beside the approach to motion_passages' passage) to a wall it crosses 0.4 m
    further on. With the comfort margin only within crossing_comfort_m (0.2 m) of the
    crossing, the robot passes the cell on the plan's own margin and still stops more
    than comfort_margin_m short of the wall. With the crossing's comfort margin over
    the whole lookahead (0.6 m, the rule before) the check holds it in front of the
    cell, BLOCKED, 0.7 m short of the wall: bench-motion motion_passages seed 1 at
    78d8695 stood there for 27 s, six BLOCKED, until its probes were used up."""
    cell = (1.0, 1.05, RADIUS + 0.04, RADIUS + 0.09)
    wall = (1.6, 1.7, -1.0, 1.0)
    predict = PredictConfig(crossing_comfort_m=reach)
    loop = Loop(MotionController(MotionControllerConfig(predict=predict, motion=NO_LOOK.motion)),
                Plant(noise=0.0))
    loop.ctrl.set_map(blocks_map(cell, wall))
    loop.ctrl.set_path([(0.0, 0.0), (2.5, 0.0)])
    closest = closest_pass(loop, [cell], 40.0)
    assert loop.out.status.startswith('BLOCKED'), loop.out.status
    if reach < 0.5:
        assert loop.plant.x > 1.2, loop.plant.x
        assert closest > 0.025, closest             # past the cell on its own margin
        assert wall[0] - (loop.plant.x + RADIUS) > predict.comfort_margin_m
    else:
        assert loop.plant.x < 0.95, loop.plant.x
    assert loop.ctrl.collisions == 0


def test_a_crossing_a_new_map_opens_to_a_body_fit_is_crossed_as_a_passage():
    """A plan across a wall the map holds closed (a probe) stops the comfort margin
    short, and looks. The next map opens the crossing to a passage 0.35 m wide (1 cm of
    rim a side: the body fits, the planner's configuration space still closes it), and
    the robot goes through on the plan's own margin there. Measured on the first map
    alone, the crossing kept the 5 cm comfort margin and the robot stood in the mouth
    until BLOCKED (bench-motion motion_passages seed 0, dbc0b30)."""
    wall = (1.0, 1.1, -1.0, 1.0)
    blocks = [(1.0, 1.1, 0.175, 1.0), (1.0, 1.1, -1.0, -0.175)]
    loop = Loop(plant=Plant(noise=0.0))
    loop.ctrl.set_map(blocks_map(wall))
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    loop.run(30.0, until=lambda o: 'look' in o.reasons)
    assert 1.0 - (loop.plant.x + RADIUS) > PredictConfig().comfort_margin_m
    while 'look' in loop.tick().reasons:
        pass
    loop.ctrl.set_map(blocks_map(*blocks))          # the look opened one more cell
    closest = closest_pass(loop, blocks, 40.0)
    assert loop.ctrl.mode == REACHED, loop.out.status
    assert closest > 0.008, closest
    assert loop.ctrl.collisions == 0


@pytest.mark.parametrize('floor', [0.005, 0.02])
def test_through_a_passage_the_map_leaves_a_centimetre_it_follows_the_plan(floor):
    """A passage 0.35 m wide in the map (1 cm of rim either side, as the planner's
    quarter-point configuration space opens it): the margin there follows the plan's
    own clearance down to passage_margin_m (5 mm), so the robot goes through on the
    plan, its rim nearly the whole centimetre off either block; with a 2 cm floor (the former margin_m) it stands in the mouth, BLOCKED, as in bench-motion
    motion_passages seed 1."""
    blocks = [(1.0, 1.1, 0.175, 1.0), (1.0, 1.1, -1.0, -0.175)]
    predict = PredictConfig(passage_margin_m=floor)
    loop = Loop(MotionController(MotionControllerConfig(predict=predict, motion=NO_LOOK.motion)),
                Plant(noise=0.0))
    loop.ctrl.set_map(blocks_map(*blocks))
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    closest = closest_pass(loop, blocks, 40.0)
    if floor < 0.01:
        assert loop.ctrl.mode == REACHED, loop.out.status
        assert closest > 0.008, closest            # the 1 cm the blocks leave, centred
    else:
        assert loop.out.status.startswith('BLOCKED') and loop.plant.x < 1.0, loop.plant.x
    assert loop.ctrl.collisions == 0



# reversing, a body stopped from behind reads a forward jolt: a spike, then a deceleration
# that takes most of the commanded speed (ImpactDetector)
REVERSE_JOLT = (3.0,) + (1.5,) * 7


def reverse_with_jolt(loop, reversing, ticks, edge=None):
    """Tick the loop; once ``reversing(loop)`` has held for 10 ticks, feed REVERSE_JOLT
    as the accelerometer's forward reading. Returns how many jolt samples were fed."""
    steady = fed = 0
    for _ in range(ticks):
        if edge is not None:
            read_edge(loop, edge)
        steady = steady + 1 if reversing(loop) else 0
        if steady > 10 and fed < len(REVERSE_JOLT):
            loop.plant.accel, fed = REVERSE_JOLT[fed], fed + 1
        loop.tick()
    return fed


def test_a_jolt_while_retreating_from_a_drop_is_no_collision():
    """Reversing from a hole's edge, the front casters come back over it and tip the
    body: in bench-motion living_room seed 0 (e32fb9e) the accelerometer read that as an
    impact mid-retreat (no contact in truth), and its mark, behind the robot, closed the
    way back. The same jolt in a retreat is no collision; in a back-off after a real
    contact, which reverses too, it is (stuck behind as well)."""
    loop = Loop(MotionController(NO_LOOK))
    loop.ctrl.set_path([(0.0, 0.0), (2.0, 0.0)])
    in_retreat = lambda lp: bool(lp.log) and lp.log[-1].source == 'retreat'
    fed = reverse_with_jolt(loop, in_retreat, round(9.0 / DT), edge=0.5)
    assert loop.ctrl.collisions == 0            # (with the impact judged: 1, and the
    assert fed == len(REVERSE_JOLT)             # retreat cut short before the jolt's end)
    assert loop.ctrl.diagnostics()['drop_retreats'] == 1
    # the back-off after hitting a wall reverses as well: there the jolt is a collision
    loop = Loop(MotionController(NO_LOOK), Plant(wall_x=1.0))
    drive_into_wall(loop)
    loop.run(10.0, until=lambda o: loop.ctrl.mode == BACKING_OFF)
    assert loop.ctrl.collisions == 1
    backing = lambda lp: lp.ctrl.mode == BACKING_OFF
    reverse_with_jolt(loop, backing, 40)
    assert loop.ctrl.collisions == 2            # (it stops backing off: stuck behind too)
