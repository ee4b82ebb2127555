"""Laser: sees only laser-visible parts, no return is inf, numpy ray cast equals pymunk's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from world_helpers import place, room_walls, table

from sims.geometry import box, cylinder
from sims.laser import Laser, Scan, beam_angles, cast_numpy, cast_pymunk
from sims.physics import Simulator
from sims.robot import LaserSpec, RobotSpec
from sims.world import World

R = RobotSpec().radius
EXACT = LaserSpec(noise_std=0.0)


def _furnished(seed: int = 0, n: int = 30) -> World:
    """A 10 x 8 m room with tables, rotated boxes and stools at random poses."""
    rng = np.random.default_rng(seed)
    items = []
    for i in range(n):
        pose = (rng.uniform(0.5, 9.5), rng.uniform(0.5, 7.5), rng.uniform(-math.pi, math.pi))
        if i % 3 == 0:
            items.append(table(*pose))
        elif i % 3 == 1:
            sx, sy = rng.uniform(0.2, 1.2, size=2)
            items.append(place("cabinet", pose, [box(f"cab{i}", 0, 0, sx, sy, 0.0, 1.0)]))
        else:
            items.append(place("stool", pose, [cylinder(f"stool{i}", 0, 0, 0.15, 0.0, 0.6)]))
    return World("furnished", "office", seed, 10.0, 8.0, room_walls(10.0, 8.0), items, (1.0, 1.0))


def _laser(spec: LaserSpec = EXACT, method: str = "numpy", seed: int = 0) -> Laser:
    return Laser(spec=spec, rng=np.random.default_rng(seed), method=method)


def _beam(angle: float, spec: LaserSpec = EXACT) -> int:
    return int(np.argmin(np.abs(beam_angles(spec) - angle)))


def test_numpy_ray_cast_agrees_with_pymunk_segment_queries_within_a_micrometre() -> None:
    sim = Simulator(world=_furnished())
    laser = _laser()
    rng = np.random.default_rng(1)
    for _ in range(25):
        pose = (rng.uniform(0.0, 10.0), rng.uniform(0.0, 8.0), rng.uniform(-4.0, 4.0))
        fast = cast_numpy(laser.geometry(sim.space), pose, laser.angles, 10.0)
        ref = cast_pymunk(sim.space, pose, laser.angles, 10.0)
        np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(ref))
        hit = np.isfinite(ref)
        np.testing.assert_allclose(fast[hit], ref[hit], rtol=0.0, atol=1e-6)


def test_scan_has_541_beams_over_270_degrees_relative_to_the_heading() -> None:
    sim = Simulator(world=World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (2.0, 2.0)))
    sim.set_pose(2.0, 2.0, 0.7)
    scan = _laser().scan(sim)
    assert isinstance(scan, Scan)
    assert scan.angles.shape == scan.ranges.shape == scan.hit.shape == (541,)
    assert scan.ranges.dtype == np.float32
    assert scan.angle_min == pytest.approx(-math.radians(135))
    assert scan.angles[-1] == pytest.approx(math.radians(135))
    assert scan.angle_increment == pytest.approx(math.radians(0.5))
    assert scan.pose == pytest.approx((2.0, 2.0, 0.7))


def test_beam_straight_ahead_reads_the_distance_to_the_wall() -> None:
    sim = Simulator(world=World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (2.0, 2.0)))
    laser = _laser()
    scan = laser.scan(sim, (1.0, 2.0, 0.0))
    assert scan.ranges[_beam(0.0)] == pytest.approx(3.0, abs=1e-6)
    scan = laser.scan(sim, (1.0, 2.0, math.pi / 2))
    assert scan.ranges[_beam(0.0)] == pytest.approx(2.0, abs=1e-6)
    assert scan.ranges[_beam(math.pi / 2)] == pytest.approx(1.0, abs=1e-6)  # west wall, left
    assert scan.ranges[_beam(-math.pi / 2)] == pytest.approx(3.0, abs=1e-6)  # east wall, right


def test_beams_with_no_return_read_inf_and_are_not_hits() -> None:
    wall = box("wall", 3.0, 0.0, 0.1, 2.0, 0.0, 2.5)
    world = World("open", "office", 0, 6.0, 6.0, [wall], [], (1.0, 0.0))
    scan = _laser(LaserSpec()).scan(Simulator(world=world), (1.0, 0.0, 0.0))
    ahead, behind = _beam(0.0), _beam(math.radians(120))
    assert scan.hit[ahead] and np.isfinite(scan.ranges[ahead])
    assert not scan.hit[behind] and scan.ranges[behind] == np.inf
    assert np.all(np.isinf(scan.ranges[~scan.hit]))
    assert np.all(scan.ranges[scan.hit] <= scan.range_max)


def test_a_wall_beyond_range_max_is_no_return() -> None:
    world = World("r", "office", 0, 14.0, 4.0, room_walls(14.0, 4.0), [], (1.0, 2.0))
    scan = _laser().scan(Simulator(world=world), (1.0, 2.0, 0.0))
    assert not scan.hit[_beam(0.0)]  # east wall 13 m away
    assert scan.hit[_beam(math.radians(135))]  # west wall 1.4 m away, edge of the view


def test_laser_sees_table_legs_but_not_the_top_or_glass() -> None:
    glass = box("glass", 3.0, 1.0, 0.02, 1.0, 0.0, 2.0, transparent=True)
    items = [table(3.0, 3.0), place("partition", (0, 0, 0), [glass])]
    sim = Simulator(
        world=World("r", "office", 0, 6.0, 4.0, room_walls(6.0, 4.0), items, (1.0, 1.0))
    )
    laser = _laser()
    between_legs = laser.scan(sim, (1.0, 3.0, 0.0)).ranges[_beam(0.0)]
    assert between_legs == pytest.approx(5.0, abs=1e-6)  # through the top to the east wall
    onto_leg = laser.scan(sim, (1.0, 2.65, 0.0)).ranges[_beam(0.0)]
    assert onto_leg == pytest.approx(3.0 - 0.55 - 0.02 - 1.0, abs=1e-6)
    through_glass = laser.scan(sim, (1.0, 1.0, 0.0)).ranges[_beam(0.0)]
    assert through_glass == pytest.approx(5.0, abs=1e-6)


def test_laser_ignores_the_robots_own_shape() -> None:
    sim = Simulator(world=World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (2.0, 2.0)))
    for method in ("numpy", "pymunk"):
        scan = _laser(method=method).scan(sim)
        assert np.all(scan.hit)
        assert scan.ranges.min() > 1.9


def test_noise_is_gaussian_on_hits_and_reproducible_from_the_seed() -> None:
    sim = Simulator(world=World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (2.0, 2.0)))
    spec = LaserSpec(noise_std=0.02)
    exact = _laser().scan(sim).ranges.astype(np.float64)
    scans = [_laser(spec, seed=7).scan(sim) for _ in range(2)]
    np.testing.assert_array_equal(scans[0].ranges, scans[1].ranges)
    err = scans[0].ranges - exact
    assert abs(err.mean()) < 0.005
    assert 0.015 < err.std() < 0.025
    other = _laser(spec, seed=8).scan(sim)
    assert not np.array_equal(other.ranges, scans[0].ranges)


def test_noisy_ranges_are_clipped_to_range_min() -> None:
    post = cylinder("post", 2.0 + 0.06, 2.0, 0.05, 0.0, 1.0)
    world = World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (2.0, 2.0))
    world.items.append(place("post", (0, 0, 0), [post]))
    spec = LaserSpec(noise_std=0.5)
    scan = _laser(spec).scan(Simulator(world=world), (2.0, 2.0, 0.0))
    assert scan.ranges[scan.hit].min() >= spec.range_min
    assert scan.ranges[scan.hit].max() <= spec.range_max


def test_a_laser_inside_a_visible_part_reads_range_min_on_every_beam() -> None:
    block = box("block", 2.0, 2.0, 1.0, 1.0, 0.0, 1.0)
    world = World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (0.5, 0.5))
    world.items.append(place("block", (0, 0, 0), [block]))
    sim = Simulator(world=world)
    for method in ("numpy", "pymunk"):
        scan = _laser(method=method).scan(sim, (2.1, 1.9, 0.3))
        assert np.all(scan.hit)
        np.testing.assert_array_equal(scan.ranges, np.float32(EXACT.range_min))


def test_hit_points_lie_on_the_walls() -> None:
    sim = Simulator(world=World("r", "office", 0, 4.0, 3.0, room_walls(4.0, 3.0), [], (1.0, 1.0)))
    scan = _laser().scan(sim, (1.0, 1.0, 0.4))
    pts = scan.hit_points()
    on_wall = (
        (np.abs(pts[:, 0]) < 1e-5)
        | (np.abs(pts[:, 0] - 4.0) < 1e-5)
        | (np.abs(pts[:, 1]) < 1e-5)
        | (np.abs(pts[:, 1] - 3.0) < 1e-5)
    )
    assert pts.shape == (int(scan.hit.sum()), 2)
    assert on_wall.all()


def test_scanning_a_bare_space_needs_a_pose() -> None:
    sim = Simulator(world=World("r", "office", 0, 4.0, 4.0, room_walls(4.0, 4.0), [], (2.0, 2.0)))
    laser = _laser()
    with pytest.raises(ValueError, match="pose"):
        laser.scan(sim.space)
    assert laser.scan(sim.space, (2.0, 2.0, 0.0)).hit.all()
