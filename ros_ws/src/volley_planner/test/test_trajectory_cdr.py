"""The JointTrajectory bytes written from numpy (volley_planner.trajectory_cdr) are the
message rclpy builds from objects, and the controller reads them as it reads any message."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory

from volley_control.reference import build_trajectory
from volley_planner import trajectory_cdr
from volley_planner.deformation_planner_node import trajectory_encoder, trajectory_message
from volley_planner.online.decision import TrajectoryArrays

NAMES = ["left_joint_1", "left_joint_2", "left_joint_3"]


def arrays(n: int, start_ns: int = 12_345_678_901, seed: int = 0, joints: int = 3, scale: float = 1.0):
    rng = np.random.default_rng(seed)
    steps = rng.integers(1, 3_000_000_000, n) if n else np.zeros(0, np.int64)
    tfs = np.concatenate([[0], np.cumsum(steps)[:-1]]).astype(np.int64) if n else np.zeros(0, np.int64)
    q, qd, qdd = (scale * rng.standard_normal((n, joints)) for _ in range(3))
    return TrajectoryArrays(start_ns, tfs, q, qd, qdd, np.arange(n))


def decoded(a: TrajectoryArrays, names=NAMES) -> JointTrajectory:
    return deserialize_message(trajectory_cdr.encode(a, names), JointTrajectory)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 197, 1000])
@pytest.mark.parametrize(
    "names", [NAMES, ["a", "bc", "def"], ["", "ab", "abcd"], ["gelenk_ä", "関節", "x" * 37]], ids=str
)
def test_the_bytes_are_the_object_built_message(n, names):
    a = arrays(n, seed=n)
    assert decoded(a, names) == trajectory_message(a, names)


@pytest.mark.parametrize(
    "start_ns",
    [0, 1, 999_999_999, 1_000_000_000, -1, -1_500_000_001, (2**31 - 1) * 10**9 + 999_999_999, -(2**31) * 10**9],
)
def test_stamps_negative_and_large(start_ns):
    a = arrays(5, start_ns=start_ns, seed=1)
    a.times_from_start_ns = np.array([-(2**31) * 10**9, -1, 0, 1_999_999_999, (2**31 - 1) * 10**9], np.int64)
    assert decoded(a) == trajectory_message(a, NAMES)


@pytest.mark.parametrize("scale", [1e-300, 1e300])
def test_extreme_and_special_values_keep_their_bits(scale):
    a = arrays(7, seed=2, scale=scale)
    a.positions[0] = [np.nan, np.inf, -np.inf]
    a.velocities[1] = [-0.0, 5e-324, np.finfo(float).max]
    m = decoded(a)
    for label in ("positions", "velocities", "accelerations"):
        got = np.array([list(getattr(p, label)) for p in m.points])
        np.testing.assert_array_equal(got.view(np.uint64), getattr(a, label).view(np.uint64))


@pytest.mark.parametrize("joints", [1, 2, 6])
def test_other_joint_counts(joints):
    a = arrays(9, seed=joints, joints=joints)
    names = [f"j{i}" for i in range(joints)]
    assert decoded(a, names) == trajectory_message(a, names)


def test_out_of_range_seconds_are_refused():
    a = arrays(3)
    a.start_ns = 2**31 * 10**9
    with pytest.raises(ValueError, match="header.stamp"):
        trajectory_cdr.encode(a, NAMES)
    a = arrays(3)
    a.times_from_start_ns[-1] = -(2**31) * 10**9 - 1
    with pytest.raises(ValueError, match="time_from_start"):
        trajectory_cdr.encode(a, NAMES)
    with pytest.raises(ValueError, match="positions"):
        trajectory_cdr.encode_points(0, [0, 1], np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((2, 3)), NAMES)


def test_frame_id_and_serialized_size_match_rclpy():
    a = arrays(4, seed=3)
    m = trajectory_message(a, NAMES)
    m.header.frame_id = "world"
    raw = trajectory_cdr.encode(a, NAMES, frame_id="world")
    assert deserialize_message(raw, JointTrajectory) == m
    # rmw may append padding beyond the data: ours is the data, which rmw's starts with
    ref = serialize_message(m)
    assert raw[:4] == ref[:4] and len(raw) <= len(ref)


def test_the_controller_builds_the_same_reference_from_it():
    a = arrays(197, start_ns=10_250_000_000, seed=4)
    m = decoded(a)
    stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
    traj = build_trajectory(
        NAMES,
        m.joint_names,
        stamp,
        [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in m.points],
        [p.positions for p in m.points],
        [p.velocities for p in m.points],
        [p.accelerations for p in m.points],
    )
    np.testing.assert_array_equal(traj.times_ns, a.start_ns + a.times_from_start_ns)
    for got, want in ((traj.q, a.positions), (traj.qd, a.velocities), (traj.qdd, a.accelerations)):
        np.testing.assert_array_equal(got, want)
    s = traj.sample(a.start_ns + 5_000_000)
    assert np.all(np.isfinite(np.concatenate([s.q, s.qd, s.qdd])))


def test_the_node_encoder_switch():
    a = arrays(5)
    assert isinstance(trajectory_encoder(NAMES)(a), bytes)
    assert trajectory_encoder(NAMES, "objects")(a) == decoded(a)
    with pytest.raises(ValueError, match="VOLLEY_TRAJECTORY_MESSAGE"):
        trajectory_encoder(NAMES, "pickle")
