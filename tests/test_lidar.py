"""Pseudo-lidar cases worked out by hand (the rule in docs/goal1.md, "Pseudo-lidar")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from course_lib.envs.lidar import pseudo_lidar

W = 2 * math.pi / 16
I3 = np.eye(3)
ORIGIN = np.zeros(3)


def lidar(points, R=I3, pos=ORIGIN, groups=None):
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return pseudo_lidar(pts, pos, R, groups or (len(pts),))[0]


def test_dead_ahead():
    out = lidar([[1.0, 0.0]])
    s = 2.0 / 3.0
    expected = np.zeros(16)
    expected[0] = s  # bin 0 starts at body +x
    expected[15] = s  # alias 0: the whole (1 - a) * s leaks into the bin before
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_behind():
    out = lidar([[-1.5, 0.0]])
    expected = np.zeros(16)
    expected[8] = expected[7] = 0.5
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_between_two_bins():
    angle = 3.5 * W  # the middle of bin 3
    out = lidar([[2.0 * math.cos(angle), 2.0 * math.sin(angle)]])
    s = 1.0 / 3.0
    expected = np.zeros(16)
    expected[3] = s
    expected[4] = expected[2] = 0.5 * s
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_quarter_into_a_bin_and_wrapping():
    angle = 15.25 * W  # bin 15, a = 0.25: the next bin wraps to 0
    out = lidar([[math.cos(angle), math.sin(angle)]])
    s = 2.0 / 3.0
    assert out[15] == pytest.approx(s)
    assert out[0] == pytest.approx(0.25 * s)
    assert out[14] == pytest.approx(0.75 * s)
    assert np.count_nonzero(out) == 3


def test_range_limit():
    assert not lidar([[3.0, 0.0]]).any()
    assert not lidar([[0.0, -3.5]]).any()
    assert lidar([[2.99, 0.0]]).max() == pytest.approx(0.01 / 3.0)


def test_nearest_object_wins_a_bin():
    out = lidar([[2.0, 0.0], [1.0, 0.0]])
    assert out[0] == pytest.approx(2.0 / 3.0)


def test_robot_frame_rotation():
    yaw = math.pi / 2  # body +x points along world +y
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(lidar([[0.0, 1.0]], R=R), lidar([[1.0, 0.0]]), atol=1e-12)
    # An object to the robot's left (world -x here) is at 90 degrees: bin 4.
    out = lidar([[-1.0, 0.0]], R=R)
    assert out.argmax() == 4


def test_groups_are_separate_and_empty_groups_read_zero():
    pts = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    out = pseudo_lidar(pts, ORIGIN, I3, (1, 0, 2))
    assert out.shape == (3, 16)
    assert out[0, 0] > 0 and not out[1].any()
    assert out[2, 8] > 0 and out[2, 4] > 0 and out[2, 0] == 0


def plain_lidar(objects_xy, robot_pos, robot_xmat, group_sizes, n_bins=16, max_dist=3.0):
    """The rule of docs/goal1.md ("Pseudo-lidar") as a plain loop, one object at a time:
    the object in the robot's frame, the bin of its angle, a strength falling linearly
    from 1 at the robot to 0 at ``max_dist``, leaking into the next bin by how far into
    its bin the object sits (``alias``) and into the previous one by the rest."""
    out = np.zeros((len(group_sizes), n_bins))
    group = np.repeat(np.arange(len(group_sizes)), group_sizes)
    for g, (x, y) in zip(group, np.asarray(objects_xy, float), strict=True):
        ego = (np.array([x, y, 0.0]) - robot_pos) @ robot_xmat    # world -> robot frame
        dist = math.hypot(ego[0], ego[1])
        angle = (math.atan2(ego[1], ego[0]) * n_bins / (2 * math.pi)) % n_bins
        b = int(angle)
        alias = angle - b
        strength = max(max_dist - dist, 0.0) / max_dist
        for where, value in ((b, strength), (b + 1, alias * strength),
                             (b - 1, (1 - alias) * strength)):
            out[g, where % n_bins] = max(out[g, where % n_bins], value)
    return out


def test_the_vectorised_lidar_reads_as_the_plain_rule_on_random_scenes():
    rng = np.random.default_rng(0)
    for _ in range(200):
        sizes = tuple(int(k) for k in rng.integers(0, 9, 3))
        objects = rng.uniform(-4, 4, (sum(sizes), 2))
        pos = np.r_[rng.uniform(-2, 2, 2), rng.uniform(0, 0.3)]
        yaw, tilt = rng.uniform(-np.pi, np.pi), rng.uniform(-0.2, 0.2)
        c, s, ct, st = math.cos(yaw), math.sin(yaw), math.cos(tilt), math.sin(tilt)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array(
            [[1, 0, 0], [0, ct, -st], [0, st, ct]])
        np.testing.assert_allclose(pseudo_lidar(objects, pos, R, sizes),
                                   plain_lidar(objects, pos, R, sizes), atol=1e-12)
