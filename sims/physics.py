"""pymunk physics of a furnished room: static parts, a differential-drive robot, bumper events.

Every part of the world becomes one static pymunk shape whose ``ShapeFilter`` categories say
who perceives it: ``ROBOT_COLLIDABLE`` when its height range overlaps the robot's body,
``LASER_VISIBLE`` when the laser plane cuts it (and it is not glass). A table is four visible,
collidable legs and an invisible but collidable top; a glass partition is collidable only.

The robot is a dynamic circle pulled by a kinematic *control body* through a pivot joint and a
gear joint with bounded force and torque (the pymunk/Chipmunk "tank" idiom). Commands move the
control body only; the joints drag the robot after it, so a contact, whose force is unbounded,
stops the robot instead of the robot pushing through furniture. A ``begin`` collision callback
reports each new contact once as a ``BumpEvent`` with the impact point on the robot's shell,
in the direction of the touched shape's nearest point. One contact is one bump: touching a
second part of an object the robot already touches (a counter's two boxes at their joint, two
walls in a corner) is the same contact, and so is a contact that closes again within
``MERGE_TIME`` seconds of the robot letting go, within ``MERGE_DISTANCE`` metres of the last
bump (the solver's chatter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk

from navstack.errors import ConfigError
from navstack.geometry import Pose, wrap_angle
from sims.geometry import Part
from sims.robot import RobotSpec
from sims.world import World

# ShapeFilter category bits. A static shape carries ROBOT_COLLIDABLE and/or LASER_VISIBLE; the
# robot's own shape carries ROBOT; queries (laser, pose checks) carry QUERY.
ROBOT_COLLIDABLE = 0b0001
LASER_VISIBLE = 0b0010
ROBOT = 0b0100
QUERY = 0b1000

#: A contact this soon after the robot let go, this close to the last bump, is that contact.
MERGE_TIME = 0.5
MERGE_DISTANCE = 0.05

#: Filter for ray casts that see only laser-visible shapes (never the robot).
LASER_QUERY_FILTER = pymunk.ShapeFilter(categories=QUERY, mask=LASER_VISIBLE)
#: Filter for overlap queries against robot-collidable shapes (never the robot).
COLLISION_QUERY_FILTER = pymunk.ShapeFilter(categories=QUERY, mask=ROBOT_COLLIDABLE)

_ROBOT_TYPE = 1
_OBSTACLE_TYPE = 2

_DEFAULT_ROBOT = RobotSpec()


@dataclass(frozen=True)
class BumpEvent:
    """A new contact between the robot and a robot-collidable part.

    ``point`` lies on the robot's shell (centre + radius * direction); ``direction`` is the unit
    vector from the robot's centre into the obstacle; ``pose`` is the robot pose at impact.
    """

    time: float
    point: tuple[float, float]
    direction: tuple[float, float]
    pose: Pose
    part: str


def _filter_for(collidable: bool, visible: bool) -> pymunk.ShapeFilter:
    categories = (ROBOT_COLLIDABLE if collidable else 0) | (LASER_VISIBLE if visible else 0)
    # QUERY in the mask lets queries find the shape; ROBOT only where the robot may touch it.
    mask = QUERY | (ROBOT if collidable else 0)
    return pymunk.ShapeFilter(categories=categories, mask=mask)


class Simulator:
    """A pymunk space holding one world's static parts and a differential-drive robot.

    ``step(v, omega, duration)`` advances the physics in ``dt`` substeps; commands are clamped
    to the robot's velocity limits and ramped at its acceleration limits (from the measured
    body velocity, so a robot blocked by a wall does not wind up a large command).
    """

    def __init__(
        self, *, world: World, robot: RobotSpec = _DEFAULT_ROBOT, dt: float = 0.01
    ) -> None:
        if not dt > 0.0:
            raise ConfigError(f"physics.dt must be > 0 seconds, got {dt!r}")
        self.world = world
        self.robot = robot
        self.dt = float(dt)
        self._time = 0.0
        self._step_time = 0.0

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.iterations = 20
        space.collision_slop = 0.001  # metres; the default 0.1 would allow 10 cm overlap
        self.space = space

        self._part_of: dict[pymunk.Shape, Part] = {}
        collidable: list[Part] = []
        visible: list[Part] = []
        shapes: list[pymunk.Shape] = []
        laser_h = robot.laser.height
        #: The object each shape belongs to: every wall is one ("walls"), every item one.
        self._group_of: dict[pymunk.Shape, str] = {}
        groups = [("walls", part) for part in world.walls] + [
            (f"item{i}", part) for i, item in enumerate(world.items) for part in item.parts
        ]
        for group, part in groups:
            is_col = part.robot_collidable(robot.body_z_min, robot.body_z_max)
            is_vis = part.laser_visible(laser_h)
            if not (is_col or is_vis):
                continue
            if part.kind == "circle":
                shape: pymunk.Shape = pymunk.Circle(
                    space.static_body, part.radius, offset=part.points[0]
                )
            else:
                shape = pymunk.Poly(space.static_body, list(part.points))
            shape.filter = _filter_for(is_col, is_vis)
            shape.collision_type = _OBSTACLE_TYPE
            shape.friction = 1.0
            shape.elasticity = 0.0
            shapes.append(shape)
            self._part_of[shape] = part
            self._group_of[shape] = group
            if is_col:
                collidable.append(part)
            if is_vis:
                visible.append(part)
        if shapes:
            space.add(*shapes)
        self.collidable_parts: tuple[Part, ...] = tuple(collidable)
        self.visible_parts: tuple[Part, ...] = tuple(visible)

        self._touching: set[pymunk.Shape] = set()
        self._new_events: list[BumpEvent] = []
        self._last_bump: BumpEvent | None = None
        self._released_at = -math.inf  # when the robot last stopped touching anything
        space.on_collision(_ROBOT_TYPE, _OBSTACLE_TYPE, begin=self._on_begin, separate=self._on_sep)

        self._body: pymunk.Body | None = None
        self._parts_robot: tuple = ()
        x, y = world.free_point
        self.set_pose(x, y, 0.0)

    # -- robot construction -------------------------------------------------------------------

    def _build_robot(self, x: float, y: float, theta: float) -> None:
        spec = self.robot
        body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0.0, spec.radius))
        body.position = (x, y)
        body.angle = theta
        shape = pymunk.Circle(body, spec.radius)
        shape.filter = pymunk.ShapeFilter(categories=ROBOT, mask=ROBOT_COLLIDABLE)
        shape.collision_type = _ROBOT_TYPE
        shape.friction = 0.3
        shape.elasticity = 0.0

        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = (x, y)
        control.angle = theta

        # Bounded traction: enough to follow the acceleration limits with a wide margin, but
        # finite, so that contacts (unbounded) win and the robot stops at obstacles.
        pivot = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0  # no position correction: the joint only matches velocities
        pivot.max_force = 10.0 * spec.mass * max(spec.max_acc, 1.0)
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = 10.0 * body.moment * max(spec.max_alpha, 1.0)

        self.space.add(body, shape, control, pivot, gear)
        self._body, self._shape, self._control = body, shape, control
        self._parts_robot = (body, shape, control, pivot, gear)

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """Teleport the robot to (x, y, theta) at rest, forgetting all contacts.

        The robot is rebuilt from scratch (body, shape, joints), so the physics after a
        ``set_pose`` does not depend on anything that happened before it.
        """
        if self._parts_robot:
            self.space.remove(*self._parts_robot)  # fires separate() for live contacts
        self._touching.clear()
        self._new_events.clear()
        self._last_bump = None
        self._released_at = -math.inf
        self._build_robot(float(x), float(y), float(theta))

    # -- state --------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated seconds since construction."""
        return self._time

    @property
    def pose(self) -> Pose:
        """Robot pose (x, y, theta) in the world frame, theta wrapped to [-pi, pi)."""
        b = self._body
        return (float(b.position.x), float(b.position.y), float(wrap_angle(b.angle)))

    @property
    def velocity(self) -> tuple[float, float]:
        """(v, omega) measured from the body: forward speed along the heading, yaw rate."""
        b = self._body
        c, s = math.cos(b.angle), math.sin(b.angle)
        vx, vy = b.velocity
        return (float(c * vx + s * vy), float(b.angular_velocity))

    @property
    def in_contact(self) -> bool:
        """True while the robot touches any robot-collidable part."""
        return bool(self._touching)

    @property
    def touching(self) -> list[str]:
        """Names of the parts the robot touches now (sorted)."""
        return sorted(self._part_of[s].name for s in self._touching)

    # -- queries ------------------------------------------------------------------------------

    def pose_collides(self, x: float, y: float, theta: float = 0.0, *, margin: float = 0.0) -> bool:
        """True when the robot's footprint at (x, y), grown by ``margin``, overlaps a
        robot-collidable part. ``theta`` is accepted for symmetry: the footprint is round."""
        r = self.robot.radius + margin
        hits = self.space.point_query((float(x), float(y)), r, COLLISION_QUERY_FILTER)
        return any(h.distance < r for h in hits)

    # -- stepping -----------------------------------------------------------------------------

    def step(self, v: float, omega: float, duration: float) -> list[BumpEvent]:
        """Drive with command (v, omega) for ``duration`` s; returns the bumps that began.

        ``duration`` is split into ``ceil(duration / dt)`` equal substeps. The command is
        clamped to ``max_v`` / ``max_omega`` and each substep's setpoint moves from the
        measured body velocity by at most ``max_acc`` / ``max_alpha`` times the substep.
        """
        if duration < 0.0 or not math.isfinite(duration):
            raise ValueError(f"step duration must be a finite number >= 0, got {duration!r}")
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"step command must be finite, got v={v!r}, omega={omega!r}")
        spec = self.robot
        v_t = min(max(float(v), -spec.max_v), spec.max_v)
        w_t = min(max(float(omega), -spec.max_omega), spec.max_omega)
        n = math.ceil(duration / self.dt - 1e-9) if duration > 0.0 else 0
        self._new_events = []
        if n == 0:
            return []
        h = duration / n
        body, control = self._body, self._control
        dv, dw = spec.max_acc * h, spec.max_alpha * h
        for _ in range(n):
            th = body.angle
            c, s = math.cos(th), math.sin(th)
            vx, vy = body.velocity
            v_m = c * vx + s * vy
            w_m = body.angular_velocity
            v_c = min(max(v_t, v_m - dv), v_m + dv)
            w_c = min(max(w_t, w_m - dw), w_m + dw)
            control.position = body.position
            control.angle = th
            control.velocity = (v_c * c, v_c * s)
            control.angular_velocity = w_c
            self._step_time = self._time + h
            self.space.step(h)
            self._time += h
        events, self._new_events = self._new_events, []
        return events

    # -- collision callbacks ------------------------------------------------------------------

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        other = arbiter.shapes[1]
        if other in self._touching:
            return
        group = self._group_of[other]
        same_object = any(self._group_of[s] == group for s in self._touching)
        self._touching.add(other)
        if same_object:
            return
        body = self._body
        cx, cy = body.position
        nx, ny = self._direction_to(other, arbiter)
        r = self.robot.radius
        point = (float(cx + r * nx), float(cy + r * ny))
        last = self._last_bump
        if (
            last is not None
            and self._step_time - self._released_at <= MERGE_TIME
            and math.hypot(point[0] - last.point[0], point[1] - last.point[1]) <= MERGE_DISTANCE
        ):
            return
        event = BumpEvent(
            time=self._step_time,
            point=point,
            direction=(float(nx), float(ny)),
            pose=self.pose,
            part=self._part_of[other].name,
        )
        self._new_events.append(event)
        self._last_bump = event

    def _direction_to(self, other: pymunk.Shape, arbiter: pymunk.Arbiter) -> tuple[float, float]:
        """Unit vector from the robot's centre towards the nearest point of ``other``; the
        contact normal when the centre is inside it, the heading when that is degenerate."""
        body = self._body
        cx, cy = body.position
        info = other.point_query((cx, cy))
        dx, dy = info.point.x - cx, info.point.y - cy
        norm = math.hypot(dx, dy)
        if info.distance > 0.0 and norm > 1e-9:
            return dx / norm, dy / norm
        nx, ny = arbiter.normal  # from the robot (shape a) towards the obstacle (shape b)
        pts = arbiter.contact_point_set.points
        if pts:
            px = sum(p.point_a.x for p in pts) / len(pts)
            py = sum(p.point_a.y for p in pts) / len(pts)
            if (px - cx) * nx + (py - cy) * ny < 0.0:
                nx, ny = -nx, -ny
        norm = math.hypot(nx, ny)
        if norm == 0.0:
            return math.cos(body.angle), math.sin(body.angle)
        return nx / norm, ny / norm

    def _on_sep(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self._touching.discard(arbiter.shapes[1])
        if not self._touching:
            self._released_at = self._step_time
