"""Local planner: dynamic window approach over (v, omega) samples, Nav2 DWB style.

Each control cycle samples ``vx_samples x vth_samples`` velocity pairs inside the window the
acceleration limits allow within one control period, rolls every pair out for ``sim_time``
seconds at once (numpy over samples x time steps; velocities ramp from the current ones at the
acceleration limits, then hold), drops rollouts whose footprint meets an obstacle and scores
the rest with weighted critics (lower is better):

- ``path_dist``: distance (m) from the rollout's end to the local path, x path_distance_bias;
- ``goal_dist``: distance (m) from the rollout's end to the local goal, the path point
  ``lookahead_distance`` ahead of the robot's projection (or the path end), x goal_distance_bias;
- ``obstacle``: highest normalised cost (cost / 252) along the rollout, x occdist_scale; with
  ``follow_forced_crossings``, not while the path crosses the highest cost short of an
  obstacle (252) within ``lookahead_distance``: the planner crosses such a cell only when
  nothing else leads to the goal (a prediction it must cross), and a rollout must not be kept
  from following it there;
- ``heading``: |yaw error| (rad) between the rollout's end heading and the path direction at its
  nearest path point, x heading_bias;
- ``oscillation``: Nav2 OscillationCritic: after the commanded v or omega changed sign, a
  sample flipping that sign again is penalised by oscillation_scale until the robot has moved
  ``oscillation_reset_dist`` or turned ``oscillation_reset_angle`` since the flip.

Footprint (circular robot): by default a pose is valid when its centre cell costs less than
INSCRIBED (253): inflation already encodes the robot radius, so this is the exact check for a
round robot on an inflated costmap. ``footprint_check='footprint'`` also checks the whole
disc of the robot (perimeter included): no LETHAL cell centre may lie within ``robot_radius``
of the pose's cell centre (a distance transform of the lethal cells, cached per costmap), for
costmaps whose inflation is smaller than the robot. A robot that already stands in inscribed
space (after a bump) may leave it: then LETHAL poses (and, for the footprint check, lethal
cells inside the disc) invalidate a rollout, and so do a pose closer to a LETHAL cell than
the start by half a cell (until it is out; when a LETHAL cell lies within the robot's radius)
and a pose back in inscribed space once out: leaving one obstacle's inscribed space never
licenses driving into the obstacle beside it (unless no moving rollout would be left).

When no rollout that drives forward is valid (free space for the centre one or two cells
wide, which a ``sim_time`` arc cannot stay in, or a smoothed path cutting a cell corner at a
bend in it), lane mode turns the robot in place to the world heading (5 degrees apart) whose
straight ``lane_step`` move is valid and gets furthest along the path, then creeps forward at
``lane_speed``; a lane move once begun runs until the robot is ``lane_step`` further along the
path, before the rotation shim may turn it back towards the path ahead. Without it the robot
turns on the spot there until the progress checker gives up.

Before sampling, a rotation shim (Nav2 RotationShimController) turns the robot in place while
the path direction (towards the path point ``forward_sampling_distance`` ahead) is more than
``rotate_to_heading_angle`` off, until it is within ``rotate_to_heading_exit_angle``. Within
``xy_goal_tolerance`` of the path end the goal is reached (latched, as Nav2's stateful goal
checker) and the command is zero, after an in-place turn to ``goal_yaw`` if one was given and
``yaw_goal_tolerance`` is set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from navstack.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    as_costs,
)
from navstack.errors import ConfigError, FieldError
from navstack.geometry import Pose, wrap_angle
from navstack.grid import sample_grid_xy
from navstack.limits import MAX_ROLLOUT_POINTS, MAX_ROLLOUT_STEPS, check_finite_fields
from navstack.planning.paths import densify


@dataclass(frozen=True)
class DwaParams:
    """Local planner parameters (Nav2 DWB names; distances in metres, critics per metre/rad)."""

    controller_frequency: float = 10.0
    sim_time: float = 1.7
    #: When no forward rollout is valid: turn to the heading whose straight move this long
    #: (m) stays valid and gets furthest along the path, and creep along it; None: never.
    lane_step: float | None = 0.1
    #: Forward speed (m/s) of that creep.
    lane_speed: float = 0.1
    #: Integration step (s) of the rollouts.
    sim_dt: float = 0.1
    vx_samples: int = 20
    vth_samples: int = 20
    #: Lowest forward speed; 0 = never reverse (the behaviour tree backs up on its own).
    min_vel_x: float = 0.0
    max_vel_x: float = 0.5
    max_vel_theta: float = 1.5
    acc_lim_x: float = 1.0
    #: Deceleration magnitude (m/s^2).
    decel_lim_x: float = 1.0
    acc_lim_theta: float = 3.0
    path_distance_bias: float = 32.0
    goal_distance_bias: float = 24.0
    occdist_scale: float = 10.0
    #: No obstacle critic while the path must cross a 252 cell (see the module docstring).
    follow_forced_crossings: bool = True
    heading_bias: float = 10.0
    oscillation_scale: float = 100.0
    oscillation_reset_dist: float = 0.05
    oscillation_reset_angle: float = 0.2
    #: Commands with |omega| (or |v|) below these do not count as a sign (oscillation critic).
    oscillation_deadband_theta: float = 0.05
    oscillation_deadband_x: float = 0.01
    #: Local goal distance ahead along the path, and the local path window the critics see.
    lookahead_distance: float = 1.0
    prune_distance: float = 2.0
    xy_goal_tolerance: float = 0.2
    #: None: the goal is a position only.
    yaw_goal_tolerance: float | None = None
    #: Rotation shim: turn in place when the path is this far off (rad); None disables it.
    rotate_to_heading_angle: float | None = 0.785
    rotate_to_heading_exit_angle: float = 0.35
    rotate_to_heading_omega: float = 1.0
    forward_sampling_distance: float = 0.5
    #: 'centre': centre cell < INSCRIBED; 'footprint': also no LETHAL cell inside the disc.
    footprint_check: str = "centre"
    #: NO_INFORMATION cells are free for the footprint (like a costmap not tracking unknown).
    allow_unknown: bool = True

    def __post_init__(self) -> None:
        check_finite_fields(self)
        positive = [
            "controller_frequency",
            "sim_time",
            "sim_dt",
            "max_vel_theta",
            "acc_lim_x",
            "decel_lim_x",
            "acc_lim_theta",
            "lookahead_distance",
            "prune_distance",
            "rotate_to_heading_omega",
            "forward_sampling_distance",
            "lane_speed",
        ]
        for key in positive:
            if not getattr(self, key) > 0:
                raise FieldError(key, f"must be > 0, got {getattr(self, key)!r}")
        non_negative = [
            "path_distance_bias",
            "goal_distance_bias",
            "occdist_scale",
            "heading_bias",
            "oscillation_scale",
            "oscillation_reset_dist",
            "oscillation_reset_angle",
            "oscillation_deadband_theta",
            "oscillation_deadband_x",
            "xy_goal_tolerance",
        ]
        for key in non_negative:
            if not getattr(self, key) >= 0:
                raise FieldError(key, f"must be >= 0, got {getattr(self, key)!r}")
        for key in ("vx_samples", "vth_samples"):
            if not (isinstance(getattr(self, key), int) and getattr(self, key) >= 1):
                raise FieldError(key, f"must be an int >= 1, got {getattr(self, key)!r}")
        if not self.max_vel_x > 0:  # before the pair: a bad max_vel_x is named as itself
            raise FieldError("max_vel_x", f"must be > 0, got {self.max_vel_x!r}")
        if not self.min_vel_x <= self.max_vel_x:
            raise FieldError(
                "min_vel_x", f"must be <= max_vel_x ({self.max_vel_x}), got {self.min_vel_x!r}"
            )
        if self.sim_dt > self.sim_time:
            raise FieldError("sim_dt", f"must be <= sim_time ({self.sim_time}), got {self.sim_dt}")
        steps = math.ceil(self.sim_time / self.sim_dt - 1e-9)
        if steps > MAX_ROLLOUT_STEPS:
            raise FieldError(
                "sim_dt",
                f"gives {steps} rollout steps (sim_time / sim_dt); the limit is "
                f"{MAX_ROLLOUT_STEPS}, got sim_dt {self.sim_dt}",
            )
        points = steps * self.vx_samples * self.vth_samples
        if points > MAX_ROLLOUT_POINTS:
            raise FieldError(
                "vx_samples",
                f"x vth_samples x rollout steps is {points}; the limit is {MAX_ROLLOUT_POINTS}",
            )
        if self.lane_step is not None and not self.lane_step > 0:
            raise FieldError("lane_step", f"must be > 0 or null, got {self.lane_step!r}")
        if self.yaw_goal_tolerance is not None and not self.yaw_goal_tolerance > 0:
            raise FieldError(
                "yaw_goal_tolerance", f"must be > 0 or null, got {self.yaw_goal_tolerance!r}"
            )
        if self.rotate_to_heading_angle is not None and not (
            0 < self.rotate_to_heading_exit_angle <= self.rotate_to_heading_angle <= math.pi
        ):
            raise FieldError(
                "rotate_to_heading_exit_angle",
                "and rotate_to_heading_angle must satisfy "
                f"0 < exit <= angle <= pi, got {self.rotate_to_heading_exit_angle!r} and "
                f"{self.rotate_to_heading_angle!r}",
            )
        if self.footprint_check not in ("centre", "footprint"):
            raise FieldError(
                "footprint_check", f"must be 'centre' or 'footprint', got {self.footprint_check!r}"
            )


@dataclass
class DwaResult:
    """One control cycle: command ``(v, omega)``, and the chosen rollout ``trajectory`` (T, 3)
    of ``(x, y, theta)`` for drawing.

    ``reason``: 'following_path', 'rotating_to_heading', 'rotating_to_lane', 'following_lane',
    'rotating_to_goal', 'goal_reached' (ok, command zero), or 'no_valid_trajectory',
    'empty_path' (not ok, command zero).
    ``scores`` holds the chosen rollout's weighted critic scores and their ``total``.
    """

    v: float
    omega: float
    ok: bool
    reason: str
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    scores: dict[str, float] = field(default_factory=dict)
    n_valid: int = 0
    local_goal: np.ndarray | None = None


#: World headings the lane mode chooses among, 5 degrees apart (fixed in the world, so the
#: choice does not drift as the robot turns).
_LANE_HEADINGS = np.radians(np.arange(-180, 180, 5.0))


def _sign(x: float, deadband: float) -> int:
    return 0 if abs(x) <= deadband else (1 if x > 0 else -1)


def _nearest_points(
    px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(S,) index of the nearest of the (L,) points q to each of the (S,) points p (the first
    of equals) and (S,) its distance (m): ``argmin`` over ``hypot`` of every pair, with
    ``hypot`` (slow) evaluated only where the squared distance leaves a choice."""
    dx = px[:, None] - qx[None, :]
    dy = py[:, None] - qy[None, :]
    sq = np.multiply(dx, dx, out=dx)
    sq += np.multiply(dy, dy, out=dy)
    nearest = np.argmin(sq, axis=1)
    # Rounded, hypot and the square root of the square sum differ by a few ulps, so the
    # hypot minimum lies among the pairs within 1e-12 (relative) of the smallest square sum.
    lim = sq[np.arange(len(px)), nearest] * (1.0 + 1e-12) + 1e-300
    if not np.isfinite(lim).all():  # NaN or overflow: hypot everywhere
        d = np.hypot(px[:, None] - qx[None, :], py[:, None] - qy[None, :])
        nearest = np.argmin(d, axis=1)
        return nearest, d[np.arange(len(px)), nearest]
    tied = np.flatnonzero(np.count_nonzero(sq <= lim[:, None], axis=1) > 1)
    if len(tied):
        d = np.hypot(px[tied, None] - qx[None, :], py[tied, None] - qy[None, :])
        d[sq[tied] > lim[tied, None]] = np.inf
        nearest[tied] = np.argmin(d, axis=1)
    return nearest, np.hypot(px - qx[nearest], py - qy[nearest])


class DwaController:
    """Dynamic window local planner for a circular differential-drive robot."""

    def __init__(self, *, params: DwaParams | None = None, robot_radius: float) -> None:
        if not robot_radius > 0:
            raise ConfigError(f"robot_radius must be > 0, got {robot_radius!r}")
        self.params = params if params is not None else DwaParams()
        self.robot_radius = float(robot_radius)
        #: (costs, resolution, metres from each cell centre to the nearest LETHAL one)
        self._clearance_cache: tuple[np.ndarray, float, np.ndarray] | None = None
        #: ((path shape, bytes, resolution), dense, arc, yaws) of the last call: the global
        #: path changes only on a replan, the controller runs every cycle.
        self._path_cache: tuple[Any, np.ndarray, np.ndarray, np.ndarray | None] | None = None
        self._vmax = self.params.max_vel_x
        self.reset()

    def reset(self) -> None:
        """Forget the latched goal, the rotation shim state and the oscillation history."""
        self._goal_latched: np.ndarray | None = None
        self._rotating = False
        self._pose: Pose = (0.0, 0.0, 0.0)
        self._last_sign = {"x": 0, "theta": 0}
        self._flip_pose: dict[str, Pose | None] = {"x": None, "theta": None}
        #: (path key, arc length) the lane mode works towards before anything else runs.
        self._lane_target: tuple[Any, float] | None = None

    # ------------------------------------------------------------------ public

    def compute(
        self,
        pose: Any,
        velocity: Any,
        path: np.ndarray,
        costmap: Any,
        *,
        goal_yaw: float | None = None,
        speed_limit: float | None = None,
    ) -> DwaResult:
        """Velocity command for robot ``pose`` (x, y, theta) moving at ``velocity`` (v, omega)
        along world ``path`` (K, 2) on ``costmap`` (``.costs``/``.info`` or (costs, info)),
        forward speed at most ``speed_limit`` (m/s) when given (Nav2's speed limit)."""
        p = self.params
        self._vmax = p.max_vel_x if speed_limit is None else min(p.max_vel_x, speed_limit)
        x, y, th = (float(c) for c in pose)
        v0, w0 = (float(c) for c in velocity)
        costs, info = as_costs(costmap)
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if len(path) == 0:
            return self._finish(DwaResult(0.0, 0.0, False, "empty_path"))
        self._update_oscillation(x, y, th)
        goal = path[-1]
        if self._goal_latched is None or not np.allclose(self._goal_latched, goal):
            self._goal_latched = None
        if math.hypot(goal[0] - x, goal[1] - y) <= p.xy_goal_tolerance:
            self._goal_latched = goal.copy()
        if self._goal_latched is not None:
            return self._at_goal(x, y, th, v0, w0, goal_yaw, costs, info)

        dense, arc, yaws = self._densified(path, info.resolution, th)
        i0 = int(np.argmin(np.hypot(dense[:, 0] - x, dense[:, 1] - y)))
        s0 = arc[i0]
        window = (arc >= s0) & (arc <= s0 + p.prune_distance)
        local, local_yaw = dense[window], yaws[window]
        local_goal = self._point_at(dense, arc, s0 + p.lookahead_distance)

        # A lane move once begun is finished first: the rotation shim would turn the robot
        # back towards the path ahead, a heading it cannot move in.
        lane_target, self._lane_target = self._lane_target, None
        if (
            lane_target is not None
            and lane_target[0] == self._path_cache[0]
            and s0 < lane_target[1]
        ):
            lane = self._lane(x, y, th, v0, w0, dense, arc, s0, costs, info, lane_target)
            if lane is not None:
                lane.local_goal = local_goal
                return self._finish(lane)

        # Rotation shim: turn in place first when the path leaves far off our heading.
        if p.rotate_to_heading_angle is not None:
            carrot = self._point_at(dense, arc, s0 + p.forward_sampling_distance)
            err = float(wrap_angle(math.atan2(carrot[1] - y, carrot[0] - x) - th))
            if abs(err) > p.rotate_to_heading_angle:
                self._rotating = True
            elif abs(err) < p.rotate_to_heading_exit_angle:
                self._rotating = False
            if self._rotating:
                res = self._rotate(x, y, th, v0, w0, err, costs, info, "rotating_to_heading")
                if res is not None:
                    res.local_goal = local_goal
                    return self._finish(res)
                self._rotating = False

        v_axis, w_axis = self._window_axes(v0, w0)
        vs, ws = np.repeat(v_axis, len(w_axis)), np.tile(w_axis, len(v_axis))
        traj = self._rollouts(x, y, th, v0, w0, v_axis, w_axis)
        valid, max_cost = self._check(traj, costs, info)
        # "Forward": faster than 2 cm/s, or than half the window's top speed when that is lower
        # (a high controller frequency, a low acceleration or speed limit).
        forward = vs > min(0.02, 0.5 * float(v_axis.max()))
        if p.lane_step is not None and not (valid & forward).any():
            target = (self._path_cache[0], s0 + p.lane_step)
            lane = self._lane(x, y, th, v0, w0, dense, arc, s0, costs, info, target)
            if lane is not None:
                lane.local_goal = local_goal
                return self._finish(lane)
        n_valid = int(valid.sum())
        if n_valid == 0:
            return self._finish(
                DwaResult(0.0, 0.0, False, "no_valid_trajectory", local_goal=local_goal)
            )

        if p.follow_forced_crossings:
            near = dense[(arc >= s0) & (arc <= s0 + p.lookahead_distance)]
            pc = sample_grid_xy(costs, info, near[:, 0], near[:, 1], LETHAL_OBSTACLE)
            if np.any(pc == MAX_NON_OBSTACLE):
                max_cost = np.maximum(max_cost - 1.0, 0.0)
        end = traj[:, -1, :]
        nearest, near_d = _nearest_points(end[:, 0], end[:, 1], local[:, 0], local[:, 1])
        scores = {
            "path_dist": p.path_distance_bias * near_d,
            "goal_dist": p.goal_distance_bias
            * np.hypot(end[:, 0] - local_goal[0], end[:, 1] - local_goal[1]),
            "obstacle": p.occdist_scale * max_cost,
            "heading": p.heading_bias * np.abs(wrap_angle(end[:, 2] - local_yaw[nearest])),
            "oscillation": p.oscillation_scale * self._oscillating(vs, ws),
        }
        total = sum(scores.values())
        total = np.where(valid, total, np.inf)
        # Standing still is never progress: away from the goal, take it only when no moving
        # rollout is valid (otherwise DWA settles in local minima at tight corners).
        moving = valid & ((np.abs(vs) > 0.02) | (np.abs(ws) > 0.1))
        if moving.any():
            total = np.where(moving, total, np.inf)
        best = int(np.argmin(total))
        res = DwaResult(
            v=float(vs[best]),
            omega=float(ws[best]),
            ok=True,
            reason="following_path",
            trajectory=traj[best],
            scores={k: float(s[best]) for k, s in scores.items()} | {"total": float(total[best])},
            n_valid=n_valid,
            local_goal=local_goal,
        )
        return self._finish(res)

    # ------------------------------------------------------------------ pieces

    def _densified(
        self, path: np.ndarray, resolution: float, th: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, 2) ``path`` densified to half a cell (repeated points dropped), (M,) arc length
        (m) and (M,) direction (rad) of the segment leaving each point (the last repeats the one
        before; ``th`` for a single point). Kept while the path and the resolution stay."""
        key = (path.shape, path.tobytes(), resolution)
        cache = self._path_cache
        if cache is not None and cache[0] == key:
            _, dense, arc, yaws = cache
        else:
            dense = densify(path, 0.5 * resolution)
            keep = np.concatenate([[True], np.hypot(*np.diff(dense, axis=0).T) > 1e-9])
            dense = dense[keep]
            seg = np.diff(dense, axis=0)
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
            yaws = np.arctan2(seg[:, 1], seg[:, 0]) if len(seg) else None
            if yaws is not None:
                yaws = np.concatenate([yaws, yaws[-1:]])
            self._path_cache = (key, dense, arc, yaws)
        if yaws is None:  # one distinct point: face it from where the robot is
            yaws = np.full(len(dense), th)
        return dense, arc, yaws

    @staticmethod
    def _point_at(dense: np.ndarray, arc: np.ndarray, s: float) -> np.ndarray:
        """World point at arc length ``s`` along a densified path (clamped to its ends)."""
        s = min(max(s, 0.0), arc[-1])
        return np.array([np.interp(s, arc, dense[:, 0]), np.interp(s, arc, dense[:, 1])])

    def _window_axes(self, v0: float, w0: float) -> tuple[np.ndarray, np.ndarray]:
        """(V,) target v and (W,) target omega values inside the dynamic window of one control
        period; the samples are every (v, omega) pair, v-major."""
        p = self.params
        dt = 1.0 / p.controller_frequency
        vmax = max(self._vmax, p.min_vel_x)
        v_lo = max(p.min_vel_x, min(v0 - p.decel_lim_x * dt, vmax))
        v_hi = min(vmax, max(v0 + p.acc_lim_x * dt, p.min_vel_x))
        w_lo = max(-p.max_vel_theta, min(w0 - p.acc_lim_theta * dt, p.max_vel_theta))
        w_hi = min(p.max_vel_theta, max(w0 + p.acc_lim_theta * dt, -p.max_vel_theta))
        v = np.linspace(v_lo, v_hi, p.vx_samples) if p.vx_samples > 1 else np.array([v_hi])
        w = np.linspace(w_lo, w_hi, p.vth_samples) if p.vth_samples > 1 else np.array([0.0])
        if w_lo < 0.0 < w_hi:
            w = np.unique(np.concatenate([w, [0.0]]))
        # Braking targets: stop at the deceleration limit, even below the window, so there is
        # a safe choice when every rollout that keeps speed would collide.
        brake = max(p.min_vel_x, 0.0)
        if brake < v_lo:
            v = np.concatenate([v, [brake]])
        return v, w

    def _rollouts(
        self,
        x: float,
        y: float,
        th: float,
        v0: float,
        w0: float,
        v: np.ndarray,
        w: np.ndarray,
        *,
        horizon: float | None = None,
    ) -> np.ndarray:
        """(V * W, T + 1, 3) poses of unicycle rollouts ramping from (v0, w0) to every target
        pair of (V,) ``v`` and (W,) ``w``, v-major, for ``horizon`` s (default sim_time). The
        speed ramp depends on the v target only, the turn (headings, sines, cosines) on the
        omega target only: each is computed once."""
        p = self.params
        n = max(round((p.sim_time if horizon is None else horizon) / p.sim_dt), 1)
        t = p.sim_dt * np.arange(1, n + 1)
        speed = v0 + np.clip(v[:, None] - v0, -p.decel_lim_x * t, p.acc_lim_x * t)  # (V, T)
        turn = w0 + np.clip(w[:, None] - w0, -p.acc_lim_theta * t, p.acc_lim_theta * t)  # (W, T)
        theta = th + np.cumsum(turn * p.sim_dt, axis=1)
        mid = theta - 0.5 * turn * p.sim_dt
        out = np.empty((len(v), len(w), n + 1, 3))
        out[:, :, 0] = (x, y, th)
        step = np.empty((len(v), len(w), n))
        for k, (trig, start) in enumerate(((np.cos(mid), x), (np.sin(mid), y))):
            np.multiply(speed[:, None, :], trig, out=step)
            step *= p.sim_dt
            np.cumsum(step, axis=2, out=step)
            step += start
            out[:, :, 1:, k] = step
        out[:, :, 1:, 2] = theta
        return out.reshape(len(v) * len(w), n + 1, 3)

    def _check(
        self, traj: np.ndarray, costs: np.ndarray, info: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """(S,) valid rollouts and (S,) highest normalised cost along each (unknown reads 0)."""
        p = self.params
        c = sample_grid_xy(costs, info, traj[:, 1:, 0], traj[:, 1:, 1], LETHAL_OBSTACLE)
        start_cost = int(
            sample_grid_xy(costs, info, traj[:1, 0, 0], traj[:1, 0, 1], LETHAL_OBSTACLE)[0]
        )
        unknown = c == NO_INFORMATION
        blocked = c == LETHAL_OBSTACLE
        escaping = start_cost == INSCRIBED_INFLATED_OBSTACLE
        if not escaping:
            blocked |= c == INSCRIBED_INFLATED_OBSTACLE
        if not p.allow_unknown:
            blocked |= unknown
        if p.footprint_check == "footprint":
            hit = self._disc_hits(costs, info)
            rc = info.world_to_cell(traj[:, 1:, :2].reshape(-1, 2))
            inside = info.in_bounds(rc)
            disc = np.ones(len(rc), dtype=bool)
            disc[inside] = hit[rc[inside, 0], rc[inside, 1]]
            blocked |= disc.reshape(blocked.shape)
        if escaping:
            # Out of inscribed space a rollout may not come back into it, and before that it
            # may not come closer (by half a cell: distances are read at cell centres) to a
            # LETHAL cell within the robot's radius than it starts: leaving one mark's
            # inscribed space is no licence to drive into the obstacle beside it. Where that
            # leaves no moving rollout (a robot facing its mark with a high min_vel_x), the
            # plain escape rule stands.
            inside = (c == INSCRIBED_INFLATED_OBSTACLE) | (c == LETHAL_OBSTACLE)
            left = np.logical_or.accumulate(~inside, axis=1)
            stricter = blocked | (left & inside)
            clear = self.clearance(costs, info)
            d = sample_grid_xy(clear, info, traj[:, :, 0], traj[:, :, 1], np.inf)
            if d[0, 0] <= self.robot_radius + info.resolution:
                stricter |= ~left & (d[:, 1:] < d[:, :1] - 0.5 * info.resolution)
            moving = np.abs(traj[:, -1, :2] - traj[:, 0, :2]).max(axis=1) > 1e-9
            if (~stricter.any(axis=1) & moving).any():
                blocked = stricter
            norm = np.where(unknown, 0.0, np.minimum(c, MAX_NON_OBSTACLE) / MAX_NON_OBSTACLE)
            # Leaving inscribed space: score by where the rollout ends, so leaving wins.
            norm = np.where(c >= INSCRIBED_INFLATED_OBSTACLE, 1.0, norm)
            return ~blocked.any(axis=1), norm[:, -1] + norm.max(axis=1)
        # the highest cost first, normalised once (dividing keeps the order)
        top = np.where(unknown, 0, np.minimum(c, MAX_NON_OBSTACLE)).max(axis=1)
        return ~blocked.any(axis=1), top / MAX_NON_OBSTACLE

    def clearance(self, costs: np.ndarray, info: Any) -> np.ndarray:
        """(rows, cols) float64: metres from each cell centre to the nearest LETHAL cell
        centre (inf without one); cached per costmap."""
        cache = self._clearance_cache
        if cache is not None and cache[1] == info.resolution and np.array_equal(cache[0], costs):
            return cache[2]
        lethal = costs == LETHAL_OBSTACLE
        if lethal.any():
            d = ndimage.distance_transform_edt(~lethal) * info.resolution
        else:
            d = np.full(costs.shape, np.inf)
        self._clearance_cache = (costs.copy(), info.resolution, d)
        return d

    def _disc_hits(self, costs: np.ndarray, info: Any) -> np.ndarray:
        """(rows, cols) bool: a LETHAL cell centre lies within robot_radius of the cell centre."""
        return self.clearance(costs, info) <= self.robot_radius

    def _update_oscillation(self, x: float, y: float, th: float) -> None:
        """Clear a recorded sign flip once the robot moved or turned far enough since it."""
        p = self.params
        for axis in ("x", "theta"):
            fp = self._flip_pose[axis]
            if fp is None:
                continue
            moved = math.hypot(x - fp[0], y - fp[1]) >= p.oscillation_reset_dist
            turned = abs(float(wrap_angle(th - fp[2]))) >= p.oscillation_reset_angle
            if moved or turned:
                self._flip_pose[axis] = None
        self._pose = (x, y, th)

    def _oscillating(self, vs: np.ndarray, ws: np.ndarray) -> np.ndarray:
        """(S,) 1.0 where a sample flips a sign that flipped recently (Nav2 oscillation)."""
        p = self.params
        out = np.zeros(len(vs))
        for axis, cand, band in (
            ("x", vs, p.oscillation_deadband_x),
            ("theta", ws, p.oscillation_deadband_theta),
        ):
            s = self._last_sign[axis]
            if self._flip_pose[axis] is not None and s != 0:
                out += (np.sign(cand) == -s) & (np.abs(cand) > band)
        return out

    def _finish(self, res: DwaResult) -> DwaResult:
        """Record the command for the oscillation critic and return the result."""
        p = self.params
        for axis, new, band in (
            ("x", res.v, p.oscillation_deadband_x),
            ("theta", res.omega, p.oscillation_deadband_theta),
        ):
            sn = _sign(new, band)
            if sn == 0:
                continue
            if self._last_sign[axis] not in (0, sn):
                self._flip_pose[axis] = self._pose
            self._last_sign[axis] = sn
        return res

    def _rotate(
        self,
        x: float,
        y: float,
        th: float,
        v0: float,
        w0: float,
        err: float,
        costs: np.ndarray,
        info: Any,
        reason: str,
    ) -> DwaResult | None:
        """In-place turn towards ``err`` (rad) with a braking profile; None if it collides."""
        p = self.params
        dt = 1.0 / p.controller_frequency
        w_max = min(p.rotate_to_heading_omega, p.max_vel_theta)
        # Braking profile: the speed from which acc_lim_theta stops exactly at the target.
        w_des = math.copysign(min(w_max, math.sqrt(2.0 * p.acc_lim_theta * abs(err))), err)
        w_cmd = float(np.clip(w_des, w0 - p.acc_lim_theta * dt, w0 + p.acc_lim_theta * dt))
        w_cmd = float(np.clip(w_cmd, -p.max_vel_theta, p.max_vel_theta))
        v_cmd = max(0.0, v0 - p.decel_lim_x * dt) if v0 > 0 else min(0.0, v0 + p.acc_lim_x * dt)
        traj = self._rollouts(x, y, th, v0, w0, np.array([v_cmd]), np.array([w_cmd]))
        valid, _ = self._check(traj, costs, info)
        if not valid[0]:
            return None
        return DwaResult(
            v=v_cmd, omega=w_cmd, ok=True, reason=reason, trajectory=traj[0], n_valid=1
        )

    def _lane(
        self,
        x: float,
        y: float,
        th: float,
        v0: float,
        w0: float,
        dense: np.ndarray,
        arc: np.ndarray,
        s0: float,
        costs: np.ndarray,
        info: Any,
        target: tuple[Any, float],
    ) -> DwaResult | None:
        """No forward rollout is valid: the free space is a lane too narrow or too bent for
        arcs, or the path cuts a cell corner there. Turn in place to the world heading (5
        degrees apart) whose straight ``lane_step`` move is valid and ends furthest along the
        path, nearest the path breaking ties; once facing it, creep forward at ``lane_speed``.
        With a result the lane move towards ``target`` (path key, arc length) is latched and
        the rotation shim released; None when no such heading exists or no creep from here is
        valid."""

        def latched(res: DwaResult | None) -> DwaResult | None:
            if res is not None:
                self._lane_target = target
                self._rotating = False
            return res

        p = self.params
        step = float(p.lane_step)
        heads = _LANE_HEADINGS
        offsets = wrap_angle(heads - th)
        # sampled finely: a robot at a cell corner must not seem to slip through it diagonally
        d = np.linspace(0.0, step, max(math.ceil(step / (0.1 * info.resolution)), 2) + 1)
        seg = np.empty((len(heads), len(d), 3))
        seg[:, :, 0] = x + np.cos(heads)[:, None] * d
        seg[:, :, 1] = y + np.sin(heads)[:, None] * d
        seg[:, :, 2] = heads[:, None]
        ok, _ = self._check(seg, costs, info)
        idx, dist = _nearest_points(seg[:, -1, 0], seg[:, -1, 1], dense[:, 0], dense[:, 1])
        gain = arc[idx] - s0
        ok &= (gain > 0.25 * step) & (dist <= step)
        if not ok.any():
            return None
        score = np.where(ok, gain - dist - 1e-3 * np.abs(offsets), -np.inf)
        # as _window_axes: min_vel_x above a speed limit wins
        speed = min(max(p.lane_speed, p.min_vel_x), max(self._vmax, p.min_vel_x))
        if not speed > 0:
            return None
        horizon = min(max(step / speed, p.sim_dt), MAX_ROLLOUT_STEPS * p.sim_dt)
        turning = abs(w0) > p.oscillation_deadband_theta
        creep, creeps = None, False  # the same move whichever heading it faces: rolled once
        for k in np.argsort(-score, kind="stable")[: int(ok.sum())]:
            err = float(offsets[k])
            if abs(err) > math.radians(2.5):
                return latched(self._rotate(x, y, th, v0, w0, err, costs, info, "rotating_to_lane"))
            if creep is None:
                speeds, omegas = np.array([speed]), np.array([0.0])
                creep = self._rollouts(x, y, th, v0, w0, speeds, omegas, horizon=horizon)
                creeps = bool(self._check(creep, costs, info)[0][0])
            if turning and not creeps:
                # facing it but still turning: the creep would curve; settle on it first
                return latched(self._rotate(x, y, th, v0, w0, err, costs, info, "rotating_to_lane"))
            if creeps:
                return latched(
                    DwaResult(
                        v=speed,
                        omega=0.0,
                        ok=True,
                        reason="following_lane",
                        trajectory=creep[0],
                        n_valid=1,
                    )
                )
        return None

    def _at_goal(
        self,
        x: float,
        y: float,
        th: float,
        v0: float,
        w0: float,
        goal_yaw: float | None,
        costs: np.ndarray,
        info: Any,
    ) -> DwaResult:
        """Goal position reached: stop, or first turn in place to ``goal_yaw``."""
        p = self.params
        if goal_yaw is not None and p.yaw_goal_tolerance is not None:
            err = float(wrap_angle(goal_yaw - th))
            if abs(err) > p.yaw_goal_tolerance:
                res = self._rotate(x, y, th, v0, w0, err, costs, info, "rotating_to_goal")
                if res is not None:
                    return self._finish(res)
        traj = np.array([[x, y, th]])
        return self._finish(DwaResult(0.0, 0.0, True, "goal_reached", trajectory=traj))
