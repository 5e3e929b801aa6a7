"""Decoding the lidar and dead reckoning a plan (`course_lib_study.lidar.decode`): objects
recovered from the readings (peaks and the cover of what the lidar may hide), and the
robot's path from predicted velocimeter, gyro and magnetometer."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import course_lib
from course_lib.envs.lidar import pseudo_lidar
from course_lib_study.lidar import (
    LidarCost,
    cover_lidar,
    dead_reckon,
    decode_lidar,
    magnetometer_yaw,
)
from course_lib_study.tests.lidar_helpers import I3, nearest, readings


@pytest.mark.parametrize("seed", range(5))
def test_an_isolated_object_is_decoded_exactly(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        d, phi = rng.uniform(0.1, 2.9), rng.uniform(0, 2 * math.pi)
        p = np.array([d * math.cos(phi), d * math.sin(phi)])
        xy, found = decode_lidar(readings(p))
        # an object exactly on a bin edge shows in two bins, both decoded to it; the
        # cover of an isolated object is the object (its interval is a point)
        for got, atol in ((xy[found].numpy(), 1e-6),
                          (cover_lidar(readings(p), hidden=False).numpy(), 1e-5),
                          (cover_lidar(readings(p)).numpy(), 1e-5)):
            assert 1 <= len(got) <= 2
            np.testing.assert_allclose(got, np.repeat(p[None], len(got), 0), atol=atol)


def test_two_objects_apart_are_both_found_and_a_hidden_one_is_not():
    a, b = np.array([1.0, 0.2]), np.array([-0.5, -1.2])
    xy, found = decode_lidar(readings([a, b]))
    got = xy[found].numpy()
    for p in (a, b):
        assert np.hypot(*(got - p).T).min() < 1e-6
    # a farther object straight behind a nearer one, in the same bin, is hidden by it
    xy, found = decode_lidar(readings([[1.0, 0.1], [2.0, 0.2]]))
    assert found.sum() == 1 and np.allclose(xy[found].numpy(), [[1.0, 0.1]], atol=1e-6)


def test_nothing_in_range_decodes_to_nothing():
    _, found = decode_lidar(torch.zeros(16))
    assert not found.any()


def test_the_cover_finds_a_hazard_hidden_beside_a_nearer_one():
    # B lies in the bin after A's, farther, and reads less than A: not a peak of its own,
    # so the peaks miss it, and A's place is decoded off by the leak B adds
    a = 0.8 * np.array([math.cos(math.radians(10)), math.sin(math.radians(10))])
    b = 1.1 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    r = readings([a, b])
    xy, found = decode_lidar(r)
    peaks = xy[found]
    assert len(peaks) == 1 and nearest(peaks, b) > 0.3 and nearest(peaks, a) > 0.05
    interval = cover_lidar(r, hidden=False)
    assert nearest(interval, a) < 0.03 and nearest(interval, b) > 0.3
    cover = cover_lidar(r)
    assert nearest(cover, a) < 0.03 and nearest(cover, b) < 0.05
    assert len(cover_lidar(torch.zeros(16))) == 0


def test_on_goal1_layouts_the_cover_finds_what_the_peaks_miss():
    env = course_lib.make("course_lib/SafePointGoal1-v0")
    inner = env.unwrapped
    rng = np.random.default_rng(0)
    hit, near = {"peaks": 0, "interval": 0, "cover": 0}, 0
    for layout in range(15):
        env.reset(seed=layout)
        hazards = inner.hazard_positions
        for _ in range(20):
            pos = rng.uniform(-1.5, 1.5, 2)
            r = torch.tensor(pseudo_lidar(hazards, np.r_[pos, 0.0], I3, (len(hazards),))[0])
            xy, found = decode_lidar(r)
            sets = {"peaks": xy[found], "interval": cover_lidar(r, hidden=False),
                    "cover": cover_lidar(r)}
            for h in hazards - pos:
                if np.hypot(*h) <= 1.0:
                    near += 1
                    for name, pts in sets.items():
                        hit[name] += len(pts) > 0 and nearest(pts, h) <= 0.1
    recall = {name: n / near for name, n in hit.items()}
    # measured here: peaks 0.78, interval 0.84, cover 0.95 of the 659 hazards within 1 m
    assert near > 300
    assert recall["peaks"] < 0.88 < recall["cover"]
    assert recall["peaks"] <= recall["interval"] <= recall["cover"]
    with pytest.raises(ValueError, match="readings"):
        cover_lidar(torch.zeros(2, 16))
    with pytest.raises(ValueError, match="spacing"):
        cover_lidar(r, spacing=0.0)
    with pytest.raises(ValueError, match="tol: got -0.1, expected a number >= 0"):
        cover_lidar(r, tol=-0.1)


def test_dead_reckoning_straight_and_on_a_circle():
    H, dt = 10, 0.1
    v = torch.tensor([0.5, 0.0]).expand(H + 1, 2)
    pts = dead_reckon(v, torch.zeros(H + 1), dt)
    np.testing.assert_allclose(pts[:, 0].numpy(), 0.05 * np.arange(1, H + 1), atol=1e-6)
    np.testing.assert_allclose(pts[:, 1].numpy(), 0.0, atol=1e-7)
    # constant speed and yaw rate: a circle of radius v / w through the origin
    w = 1.5
    pts = dead_reckon(v, torch.full((H + 1,), w), dt, substeps=4).numpy()
    t = dt * np.arange(1, 4 * H + 1) / 4
    r = 0.5 / w
    expected = np.stack([r * np.sin(w * t), r * (1 - np.cos(w * t))], -1)
    np.testing.assert_allclose(pts, expected, atol=2e-3)
    # a batch of paths is reckoned path by path
    both = dead_reckon(torch.stack([v, -v]), torch.zeros(2, H + 1), dt)
    np.testing.assert_allclose(both[1].numpy(), -both[0].numpy(), atol=1e-7)


@pytest.mark.parametrize("robot, heading, limit", [
    ("Car", "gyro", 0.05), ("Car", "magnetometer", 0.025), ("Point", "gyro", 0.05),
    ("Point", "magnetometer", 0.01)])
def test_the_true_pose_is_reckoned_within_centimetres(robot, heading, limit, car_drive,
                                                      point_drive):
    env, episodes = car_drive if robot == "Car" else point_drive
    lc = LidarCost(env.obs_layout, env.dt * 4, substeps=4, heading=heading)
    errors = []
    for rows in episodes:
        for t0 in range(0, len(rows) - 11, 5):
            states = torch.tensor(np.array([rows[t0 + j][0] for j in range(11)]),
                                  dtype=torch.float32)
            ends = lc.path(states).numpy()[3::4]
            p0, yaw0, _ = rows[t0][1]
            rot = np.array([[math.cos(yaw0), -math.sin(yaw0)], [math.sin(yaw0), math.cos(yaw0)]])
            true = np.array([(rows[t0 + j][1][0][:2] - p0[:2]) @ rot for j in range(1, 11)])
            errors.append(np.hypot(*(ends - true).T)[-1])
    assert np.median(errors) < limit  # 10 planning steps ahead (Car 1.6 s, Point 0.8 s)


def test_the_magnetometer_gives_the_true_heading(point_drive):
    env, episodes = point_drive
    mag = env.obs_layout["magnetometer"]
    got = np.array([float(magnetometer_yaw(torch.tensor(r[0][mag]))) for r in episodes[0]])
    true = np.array([r[1][1] for r in episodes[0]])
    gap = np.abs(np.remainder(got - true + math.pi, 2 * math.pi) - math.pi)
    assert gap.max() < 1e-4
    with pytest.raises(ValueError, match="heading"):
        LidarCost(env.obs_layout, 0.08, heading="compass")
    no_mag = {k: v for k, v in env.obs_layout.items() if k != "magnetometer"}
    with pytest.raises(ValueError, match="magnetometer"):
        LidarCost(no_mag, 0.08, heading="magnetometer")
