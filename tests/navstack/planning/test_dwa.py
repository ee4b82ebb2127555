"""DWA local planner: doorway closed loop, goal, rotation shim, window, footprint, oscillation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from navstack.errors import ConfigError
from navstack.grid import GridInfo
from navstack.planning.astar import AStarPlanner
from navstack.planning.dijkstra import DijkstraPlanner
from navstack.planning.dwa import DwaController, DwaParams
from navstack.planning.smoother import SmootherParams, VelocitySmoother

RES = 0.05
RADIUS = 0.275


def inflate(occupied: np.ndarray, *, inscribed: float = RADIUS, radius: float = 0.55) -> np.ndarray:
    """costmap_2d inflation of a bool obstacle grid (uint8 costs)."""
    d = ndimage.distance_transform_edt(~occupied) * RES
    cost = np.where(d <= radius, 252.0 * np.exp(-10.0 * (d - inscribed)), 0.0)
    cost = np.where(d <= inscribed, 253, np.minimum(cost, 252)).astype(np.uint8)
    cost[occupied] = 254
    return cost


@pytest.fixture(scope="module")
def doorway() -> tuple[np.ndarray, GridInfo]:
    """6 x 4 m room split at x = 3 m by a 0.2 m wall with a 0.9 m gap centred at y = 2 m."""
    info = GridInfo(resolution=RES, width=120, height=80)
    xs, ys = info.cell_centres()
    occ = (np.abs(xs - 3.0) <= 0.1) & (np.abs(ys - 2.0) >= 0.45)
    return inflate(occ), info


def open_floor(cols: int = 80, rows: int = 80) -> tuple[np.ndarray, GridInfo]:
    info = GridInfo(resolution=RES, width=cols, height=rows)
    return np.zeros(info.shape, np.uint8), info


def straight_path(x0: float, x1: float, y: float) -> np.ndarray:
    xs = np.arange(x0, x1 + 1e-9, RES)
    return np.stack([xs, np.full_like(xs, y)], axis=-1)


def test_robot_passes_a_doorway_and_reaches_the_goal_without_oscillating(doorway) -> None:
    costs, info = doorway
    goal = (5.0, 3.2)
    plan = DijkstraPlanner().plan((costs, info), (1.0, 0.8), goal)
    assert plan.ok
    ctl = DwaController(robot_radius=RADIUS)
    smoother = VelocitySmoother(params=SmootherParams(rate_hz=10.0))
    x, y, th, v, w = 1.0, 0.8, 0.0, 0.0, 0.0
    flips, last_sign, worst_cost, passed_door = 0, 0, 0, False
    for _ in range(250):  # 25 s of robot time at 10 Hz
        res = ctl.compute((x, y, th), (v, w), plan.path, (costs, info))
        assert res.ok, res.reason
        if res.reason == "goal_reached":
            break
        v, w = smoother.smooth((res.v, res.omega))
        for _ in range(10):
            th += w * 0.01
            x += v * math.cos(th) * 0.01
            y += v * math.sin(th) * 0.01
        sign = 0 if abs(w) < 0.05 else int(np.sign(w))
        flips += int(sign != 0 and last_sign != 0 and sign != last_sign)
        last_sign = sign or last_sign
        r, c = info.world_to_cell(np.array([x, y]))
        worst_cost = max(worst_cost, int(costs[r, c]))
        passed_door |= x > 3.3
    assert res.reason == "goal_reached"
    assert passed_door
    assert math.hypot(x - goal[0], y - goal[1]) <= 0.2 + 0.05
    assert worst_cost < 253
    assert flips <= 4


def test_robot_within_xy_goal_tolerance_stops_with_goal_reached() -> None:
    costs, info = open_floor()
    ctl = DwaController(robot_radius=RADIUS)
    res = ctl.compute((2.9, 2.0, 0.0), (0.3, 0.0), straight_path(1.0, 3.0, 2.0), (costs, info))
    assert res.ok and res.reason == "goal_reached"
    assert (res.v, res.omega) == (0.0, 0.0)


def test_path_behind_the_robot_makes_it_turn_in_place_towards_it_first() -> None:
    costs, info = open_floor()
    ctl = DwaController(robot_radius=RADIUS)
    # Robot at (2, 2) facing +x; the path leaves towards -x, slightly to the robot's left.
    path = np.stack([np.linspace(2.0, 0.5, 31), np.linspace(2.0, 2.3, 31)], axis=-1)
    res = ctl.compute((2.0, 2.0, 0.0), (0.0, 0.0), path, (costs, info))
    assert res.ok and res.reason == "rotating_to_heading"
    assert res.v == 0.0
    assert res.omega > 0.0


def test_commands_stay_inside_the_dynamic_window_of_one_control_period() -> None:
    costs, info = open_floor()
    p = DwaParams()
    ctl = DwaController(params=p, robot_radius=RADIUS)
    path = np.stack([np.linspace(1.0, 3.5, 51), np.linspace(1.0, 3.0, 51)], axis=-1)
    res = ctl.compute((1.0, 1.0, 0.3), (0.2, -0.4), path, (costs, info))
    dt = 1.0 / p.controller_frequency
    assert res.ok and res.reason == "following_path"
    assert 0.2 - p.decel_lim_x * dt - 1e-9 <= res.v <= 0.2 + p.acc_lim_x * dt + 1e-9
    assert -0.4 - p.acc_lim_theta * dt - 1e-9 <= res.omega <= -0.4 + p.acc_lim_theta * dt + 1e-9
    assert res.trajectory.shape[1] == 3 and len(res.trajectory) > 2


def test_robot_at_speed_just_before_a_wall_gets_no_valid_trajectory_and_a_zero_command() -> None:
    info = GridInfo(resolution=RES, width=80, height=80)
    occ = np.zeros(info.shape, bool)
    occ[:, 50:] = True
    costs = inflate(occ)
    # Wall face at x = 2.5 m; inscribed space starts 0.275 m before it.
    ctl = DwaController(robot_radius=RADIUS)
    res = ctl.compute((2.17, 2.0, 0.0), (0.5, 0.0), straight_path(2.1, 3.5, 2.0), (costs, info))
    assert not res.ok and res.reason == "no_valid_trajectory"
    assert (res.v, res.omega) == (0.0, 0.0)


def test_disc_footprint_check_rejects_poses_the_centre_check_lets_through() -> None:
    # No inflation: a thin lethal line 0.15 m to the robot's side, inside its 0.275 m radius.
    costs, info = open_floor()
    costs[43, :] = 254  # row 43 spans y = 2.15..2.20 m
    path = straight_path(1.0, 3.5, 2.0)
    centre = DwaController(robot_radius=RADIUS)
    disc = DwaController(params=DwaParams(footprint_check="footprint"), robot_radius=RADIUS)
    assert centre.compute((1.0, 2.0, 0.0), (0.0, 0.0), path, (costs, info)).ok
    res = disc.compute((1.0, 2.0, 0.0), (0.0, 0.0), path, (costs, info))
    assert not res.ok and res.reason == "no_valid_trajectory"


def test_second_omega_sign_flip_before_the_robot_moves_is_suppressed() -> None:
    costs, info = open_floor()
    path = straight_path(1.0, 3.5, 2.0)
    here = (1.0, 2.0)
    left_of_path = (*here, 0.08)  # facing left of the path: the best turn is negative
    right_of_path = (*here, -0.08)  # the best turn is positive
    params = DwaParams(oscillation_deadband_theta=0.01)
    fresh = DwaController(params=params, robot_radius=RADIUS)
    assert fresh.compute(right_of_path, (0.2, 0.0), path, (costs, info)).omega > 0.01

    ctl = DwaController(params=params, robot_radius=RADIUS)
    assert ctl.compute(right_of_path, (0.2, 0.0), path, (costs, info)).omega > 0.01
    assert ctl.compute(left_of_path, (0.2, 0.0), path, (costs, info)).omega < -0.01  # a flip
    res = ctl.compute(right_of_path, (0.2, 0.0), path, (costs, info))
    assert res.omega <= 0.01
    assert res.scores["oscillation"] == 0.0


def test_goal_yaw_is_reached_by_turning_in_place_when_a_yaw_tolerance_is_set() -> None:
    costs, info = open_floor()
    ctl = DwaController(params=DwaParams(yaw_goal_tolerance=0.1), robot_radius=RADIUS)
    path = straight_path(1.0, 3.0, 2.0)
    res = ctl.compute((2.95, 2.0, 0.0), (0.0, 0.0), path, (costs, info), goal_yaw=1.5)
    assert res.reason == "rotating_to_goal" and res.omega > 0 and res.v == 0.0
    res = ctl.compute((2.95, 2.0, 1.45), (0.0, 0.0), path, (costs, info), goal_yaw=1.5)
    assert res.reason == "goal_reached"


def test_empty_path_gives_a_zero_command_and_not_ok() -> None:
    costs, info = open_floor()
    res = DwaController(robot_radius=RADIUS).compute(
        (1, 1, 0), (0, 0), np.zeros((0, 2)), (costs, info)
    )
    assert not res.ok and res.reason == "empty_path" and (res.v, res.omega) == (0.0, 0.0)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("sim_time", 0.0),
        ("vx_samples", 0),
        ("acc_lim_theta", -1.0),
        ("footprint_check", "box"),
        ("lane_step", 0.0),
        ("lane_speed", 0.0),
    ],
)
def test_invalid_controller_parameters_raise_config_error_naming_the_key(key, value) -> None:
    with pytest.raises(ConfigError, match=key):
        DwaParams(**{key: value})


def test_a_negative_max_vel_x_is_named_as_itself_not_as_min_vel_x() -> None:
    with pytest.raises(ConfigError, match=r"^max_vel_x must be > 0, got -1.0"):
        DwaParams(max_vel_x=-1.0)


def _crossing_drive(follow: bool) -> float:
    """Metres driven in 6 s along a straight path through a 0.6 m band costing 252 (the
    most short of an obstacle: a crossing the planner took because nothing else leads on)."""
    costs, info = open_floor()
    costs[:, 40:52] = 252
    ctrl = DwaController(params=DwaParams(follow_forced_crossings=follow), robot_radius=RADIUS)
    path = straight_path(0.5, 3.5, 2.0)
    pose, vel = (0.9, 2.0, 0.0), (0.0, 0.0)
    for _ in range(60):
        r = ctrl.compute(pose, vel, path, (costs, info))
        th = pose[2] + r.omega * 0.1
        pose = (pose[0] + r.v * math.cos(th) * 0.1, pose[1] + r.v * math.sin(th) * 0.1, th)
        vel = (r.v, r.omega)
    return pose[0] - 0.9


def test_the_controller_follows_a_path_through_a_cost_it_must_cross() -> None:
    assert _crossing_drive(True) > 2.0  # through the band and beyond
    assert _crossing_drive(False) < 1.2  # the obstacle critic alone holds it before the band


@pytest.mark.parametrize("path", [[[3.0, 2.0]], [[3.0, 2.0], [3.0, 2.0], [3.0, 2.0]]])
def test_a_one_point_path_away_from_the_robot_drives_towards_it(path) -> None:
    """A path of one distinct point (the goal alone) is followed, not an IndexError."""
    costs, info = open_floor()
    ctl = DwaController(robot_radius=RADIUS)
    res = ctl.compute((1.0, 2.0, 0.0), (0.0, 0.0), np.array(path), (costs, info))
    assert res.ok and res.v > 0.0


def test_a_robot_escaping_one_obstacle_is_not_let_into_the_one_beside_it() -> None:
    # Just bumped: a mark 0.225 m behind (the robot is in its inscribed space) and a wall face
    # 0.6 m ahead. Leaving the mark's inscribed space is allowed; coming closer to the mark, or
    # driving on into the wall's inscribed space once out, is not (before, only LETHAL cells
    # blocked an escaping rollout, so it could drive into the obstacle beside it).
    info = GridInfo(resolution=RES, width=80, height=80)
    occ = np.zeros(info.shape, bool)
    occ[:, 50:] = True  # wall face at x = 2.5 m
    occ[40, 33] = True  # the mark, centre (1.675, 2.025)
    costs = inflate(occ)
    ctl = DwaController(robot_radius=RADIUS)

    def rollout(xs) -> np.ndarray:
        xs = np.asarray(xs, dtype=float)
        return np.stack([xs, np.full_like(xs, 2.025), np.zeros_like(xs)], axis=-1)[None]

    start = 1.9
    assert costs[40, 38] == 253  # escaping
    away = rollout(np.linspace(start, 2.1, 8))  # out of the mark's space, short of the wall's
    deeper = rollout(np.linspace(start, 1.8, 8))  # towards the mark
    through = rollout(np.linspace(start, 2.35, 8))  # out, then into the wall's inscribed space
    valid, _ = ctl._check(np.concatenate([away, deeper, through]), costs, info)
    assert valid.tolist() == [True, False, False]
    # with no moving way out under that rule, the plain escape rule stands (no trap)
    valid, _ = ctl._check(np.concatenate([deeper, through]), costs, info)
    assert valid.tolist() == [True, True]


def _lane_drive(params: DwaParams, start: tuple[float, float, float]) -> tuple[bool, set[str]]:
    """(goal reached within 30 s, the controller's reasons) for a robot driving the planner's
    path up a lane one cell wide (cost 160 between inscribed cells), round a right-angle bend
    and on into open floor: free space no 1.7 s arc stays in, and a bend whose corner the
    8-connected path cuts."""
    info = GridInfo(resolution=RES, width=60, height=60)
    costs = np.full(info.shape, 253, np.uint8)
    costs[5:31, 20] = 160  # north ...
    costs[30, 20:45] = 160  # ... then east
    costs[31, 21:24] = 225
    costs[25:36, 44:56] = 0
    plan = AStarPlanner().plan((costs, info), start[:2], (2.5, 1.5))
    assert plan.ok
    ctl = DwaController(params=params, robot_radius=RADIUS)
    pose, vel, reasons = start, (0.0, 0.0), set()
    for _ in range(300):
        r = ctl.compute(pose, vel, plan.path, (costs, info))
        reasons.add(r.reason)
        if r.reason == "goal_reached":
            return True, reasons
        th = pose[2] + r.omega * 0.1
        pose = (pose[0] + r.v * math.cos(th) * 0.1, pose[1] + r.v * math.sin(th) * 0.1, th)
        vel = (r.v, r.omega)
    return False, reasons


@pytest.mark.parametrize(
    "start",
    [
        (20.999 * RES, 6.5 * RES, math.radians(70)),  # on the lane's edge, heading off it
        (20.5 * RES, 6.5 * RES, math.radians(90)),  # on its axis, along it
        (20.999 * RES, 28.5 * RES, math.radians(60)),  # just before the bend
        (20.7 * RES, 12.2 * RES, math.radians(105)),  # arrives at the lane heading turning
    ],
)
def test_a_robot_follows_a_lane_one_cell_wide_round_a_bend(start) -> None:
    reached, reasons = _lane_drive(DwaParams(), start)
    assert reached and "following_lane" in reasons
    # Without lane mode it turns on the spot in the lane until the time runs out.
    assert not _lane_drive(DwaParams(lane_step=None), start)[0]


@pytest.mark.parametrize("params", [{"controller_frequency": 50.0}, {"acc_lim_x": 0.15}])
def test_lane_mode_stays_off_on_open_floor_when_the_window_is_slow(params) -> None:
    # From rest the window's top speed is acc_lim_x / controller_frequency (0.02 m/s and less
    # here): slow forward rollouts are forward rollouts all the same.
    costs, info = open_floor()
    ctl = DwaController(params=DwaParams(**params), robot_radius=RADIUS)
    dt = 1.0 / ctl.params.controller_frequency
    pose, vel = (1.0, 2.0, math.radians(12)), (0.0, 0.0)
    for _ in range(60):
        r = ctl.compute(pose, vel, straight_path(1.0, 3.0, 2.0), (costs, info))
        assert r.reason == "following_path"
        th = pose[2] + r.omega * dt
        pose = (pose[0] + r.v * math.cos(th) * dt, pose[1] + r.v * math.sin(th) * dt, th)
        vel = (r.v, r.omega)
    assert pose[0] > 1.05


def test_a_tiny_speed_limit_gives_a_bounded_rollout() -> None:
    costs, info = open_floor()
    r = DwaController(robot_radius=RADIUS).compute(
        (1.0, 2.0, 0.0), (0.0, 0.0), straight_path(1.0, 3.0, 2.0), (costs, info), speed_limit=1e-6
    )
    assert len(r.trajectory) <= 1001 and r.v <= 1e-6
