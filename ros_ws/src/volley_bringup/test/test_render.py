"""``volley render`` (volley_bringup.render) on bags written from a real scripted run of the
MuJoCo simulator (volley_sim.sim_core.AirTableSim): real messages serialized with rclpy,
written with rosbags' rosbag2 Writer (version 9 + MCAP), rendered offscreen (MUJOCO_GL=egl).

Checks the data, not just that files exist: the number and size of the frames follow the
bag's sim duration and --fps, the puck is drawn where the ground truth says it was in each
frame (dark pixels there, table colour where it was not), the predicted path is drawn, and a
bag without the needed topics is a clear error with exit code 1 and no traceback.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from volley_bringup import render  # noqa: E402

from render_camera import pixel, stamp  # noqa: E402  (this folder, on sys.path under pytest)
from volley_bringup.bags import decode_cdr  # noqa: E402

pytestmark = pytest.mark.timeout(180)
DT_NS = 1_000_000
ROBOTS = ("left", "right")


def write_sim_bag(path: Path, steps: int, *, robots=ROBOTS, truth: bool = True, plans: bool = True) -> dict:
    """Run AirTableSim for ``steps`` ms with a thrown puck and PD-held arms (the left one
    tracking the database's paper-example motion from t = 0.1 s) and record it. Returns
    the ground truth by stamp and the published prediction / trajectory."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from volley_description import joint_names
    from volley_perception.flight_predictor import FlightPredictor, PuckState as PredState
    from volley_planner.database.motion_database import MotionDatabase
    from volley_sim.sim_core import AirTableSim, PuckState

    store = get_typestore(Stores.ROS2_JAZZY)
    sim = AirTableSim()
    throw = PuckState(x=-0.6, y=0.9, yaw=0.3, vx=1.4, vy=0.5, wz=0.0)
    sim.set_puck_state(throw)
    motion = MotionDatabase.load()["paper_example"]
    plan_start_ns = 100 * DT_NS
    rest = {r: sim.cell.rest_q(r) for r in ROBOTS}
    kp, kd = np.array([400.0, 300.0, 100.0]), np.array([40.0, 30.0, 10.0])
    truth_by_stamp, out = {}, {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}

        def conn(topic, msgtype):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            return conns[topic]

        def write(topic, msgtype, msg, t_ns):
            writer.write(conn(topic, msgtype), t_ns, serialize_message(msg))

        if plans:
            pred = FlightPredictor(sim.cell).predict(PredState(throw.x, throw.y, throw.vx, throw.vy), horizon=1.0)
            path_msg = PathMsg()
            path_msg.header.frame_id = "table"
            for t in np.arange(0.0, 1.0, 0.01):
                ps = PoseStamped()
                s = pred.state_at(t)
                ps.header.frame_id = "table"
                stamp(ps.header.stamp, int(round(t * 1e9)))
                ps.pose.position.x, ps.pose.position.y = float(s.x), float(s.y)
                ps.pose.orientation.w = 1.0
                path_msg.poses.append(ps)
            write("/left/puck_prediction", "nav_msgs/msg/Path", path_msg, 0)
            traj = JointTrajectory()
            stamp(traj.header.stamp, plan_start_ns)
            traj.joint_names = joint_names("left")
            for k in range(0, len(motion.dense.t), 10):
                pt = JointTrajectoryPoint(
                    positions=[float(v) for v in motion.dense.q[k]],
                    velocities=[float(v) for v in motion.dense.qd[k]],
                    accelerations=[float(v) for v in motion.dense.qdd[k]],
                )
                pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(
                    int(round(motion.dense.t[k] * 1e9)), 1_000_000_000
                )
                traj.points.append(pt)
            write("/left/joint_trajectory", "trajectory_msgs/msg/JointTrajectory", traj, plan_start_ns)
            out["prediction"], out["trajectory"] = pred, traj
        for _ in range(steps + 1):
            t = sim.time_ns
            for r in robots:
                q, qd = sim.arm_state(r)
                js = JointState(
                    name=joint_names(r),
                    position=[float(v) for v in q],
                    velocity=[float(v) for v in qd],
                    effort=[float(v) for v in sim.torque[r]],
                )  # as air_table_sim publishes them
                stamp(js.header.stamp, t)
                write(f"/{r}/joint_states", "sensor_msgs/msg/JointState", js, t)
            s = sim.puck_state()
            if truth:
                od = Odometry()
                od.header.frame_id, od.child_frame_id = "table", "puck"
                stamp(od.header.stamp, t)
                od.pose.pose.position.x, od.pose.pose.position.y = s.x, s.y
                od.pose.pose.orientation.z, od.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
                write("/sim/puck/ground_truth", "nav_msgs/msg/Odometry", od, t)
            truth_by_stamp[t] = s
            for r in ROBOTS:  # PD to the rest pose; left tracks the plan once it starts
                q, qd = sim.arm_state(r)
                qd_ref, q_ref = np.zeros(3), rest[r]
                if plans and r == "left" and t >= plan_start_ns:
                    k = min(
                        int(np.searchsorted(motion.dense.t, (t - plan_start_ns) / 1e9 - 1e-9)), len(motion.dense.t) - 1
                    )
                    q_ref, qd_ref = motion.dense.q[k], motion.dense.qd[k]
                sim.apply_effort(r, kp * (q_ref - q) + kd * (qd_ref - qd))
            sim.step()
    out["truth"] = truth_by_stamp
    return out


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("render") / "rally"
    data = write_sim_bag(path, steps=400)  # 0.4 s of sim time, stamps 0 ... 400 ms
    return path, data


def _frames(folder: Path) -> list[np.ndarray]:
    from PIL import Image

    return [np.asarray(Image.open(p).convert("RGB")) for p in sorted(folder.glob("frame_*.png"))]


@pytest.mark.slow
def test_png_frames_follow_the_sim_time_and_show_the_puck_where_it_was(sim_bag, tmp_path):
    from volley_description import load_cell

    bag, data = sim_bag
    out = tmp_path / "frames"
    res = render.render_bag(bag, out, fps=50, width=640, height=480, progress=False, label=False)
    # 0.4 s of sim time at 50 fps: frames at 0, 20, ..., 400 ms
    assert res.kind == "frames" and res.frames == 21
    assert (res.sim_start, res.sim_end) == (0.0, 0.4)
    frames = _frames(out)
    assert len(frames) == 21 and all(f.shape == (480, 640, 3) for f in frames)
    cell = load_cell()
    d = cell.make_data()
    import mujoco

    mujoco.mj_forward(cell.model, d)
    r = cell.params["puck"]["radius"]
    z = cell.params["table"]["surface_z"]

    def puck_px(k):
        s = data["truth"][k * 20 * DT_NS]
        # half a radius off the centre across the puck's x axis: clear of the white stripe
        # along +x and of the predicted path (which runs through the centre along the flight)
        return pixel(cell, d, 640, 480, (s.x - 0.5 * r * math.sin(s.yaw), s.y + 0.5 * r * math.cos(s.yaw), z))

    a, b = 2, 18
    (ua, va), (ub, vb) = puck_px(a), puck_px(b)
    assert math.hypot(ua - ub, va - vb) > 30, "the puck should have moved across the image"
    dark = lambda img, u, v: img[v - 1 : v + 2, u - 1 : u + 2].mean() < 140  # noqa: E731 - black puck, lit
    light = lambda img, u, v: img[v - 1 : v + 2, u - 1 : u + 2].mean() > 200  # noqa: E731 - table surface
    assert dark(frames[a], ua, va) and dark(frames[b], ub, vb), "no puck where the ground truth puts it"
    assert light(frames[a], ub, vb) and light(frames[b], ua, va), "puck drawn where it was not"
    assert np.abs(frames[a].astype(int) - frames[b].astype(int)).max() > 100
    # the predicted path (green) is drawn ahead of the puck: its point 0.4 s after the throw
    s = data["prediction"].state_at(0.4)
    u, v = pixel(cell, d, 640, 480, (s.x, s.y, z))
    patch = frames[a][v - 2 : v + 3, u - 2 : u + 3].reshape(-1, 3).astype(int)
    assert np.any((patch[:, 1] > patch[:, 0] + 60) & (patch[:, 1] > patch[:, 2] + 40)), "no predicted path"
    # the planned paddle path (left arm, orange) is there once the plan started (t >= 0.1 s)
    geo = render.CellGeometry(cell)
    mid = geo.paddle_path("left", [data["trajectory"].points[30].positions])[0]
    u, v = pixel(cell, d, 640, 480, mid)
    before, during = frames[2][v - 2 : v + 3, u - 2 : u + 3], frames[10][v - 2 : v + 3, u - 2 : u + 3]
    assert np.abs(before.astype(int) - during.astype(int)).max() > 60, "no planned paddle path after its start"


def test_mp4_has_the_frames_of_the_sim_duration(sim_bag, tmp_path):
    import imageio_ffmpeg

    bag, _ = sim_bag
    out = tmp_path / "rally.mp4"
    res = render.render_bag(bag, out, fps=25, width=320, height=240, progress=False)
    assert res.kind == "video" and res.frames == 11  # 0.4 s at 25 fps: 0, 40, ..., 400 ms
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert tuple(meta["size"]) == (320, 240) and meta["fps"] == pytest.approx(25.0)
    decoded = [np.frombuffer(f, np.uint8).reshape(240, 320, 3) for f in reader]
    assert len(decoded) == 11
    assert np.abs(decoded[0].astype(int) - decoded[-1].astype(int)).max() > 60, "nothing moved in the video"


def test_cli_renders_and_reports_the_rate(sim_bag, tmp_path):
    bag, _ = sim_bag
    out = tmp_path / "cli_frames"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "volley_bringup.render",
            str(bag),
            "--out",
            str(out),
            "--fps",
            "10",
            "--width",
            "160",
            "--height",
            "120",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "rendered 5 frames (160x120, 10 fps" in proc.stdout and "frames/s" in proc.stdout
    assert "render [" in proc.stderr  # the progress bar
    assert len(list(out.glob("frame_*.png"))) == 5


def test_bag_without_the_needed_topics_is_a_clear_error(tmp_path):
    bag = tmp_path / "no_right"
    write_sim_bag(bag, steps=20, robots=("left",), plans=False)
    with pytest.raises(render.RenderError, match=r"no messages on /right/joint_states"):
        render.render_bag(bag, tmp_path / "x", progress=False)
    proc = subprocess.run(
        [sys.executable, "-m", "volley_bringup.render", str(bag), "--out", str(tmp_path / "y")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    assert "volley render:" in proc.stderr and "/right/joint_states" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "y").exists()
    # only one robot asked for: renders
    res = render.render_bag(bag, tmp_path / "left_only", robots=("left",), fps=500, width=64, height=48, progress=False)
    assert res.frames == 11  # 20 ms at 500 fps


def test_not_a_bag_is_a_clear_error(tmp_path):
    (tmp_path / "empty").mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "volley_bringup.render", str(tmp_path / "empty")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 1 and "not a readable rosbag2 bag" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "volley_bringup.render", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 1 and "no such bag" in proc.stderr


def test_cdr_that_rosbags_rejects_is_read_with_rclpy():
    """rmw_fastrtps aligns after an empty float64 sequence; rosbags alone rejects that."""
    from rclpy.serialization import serialize_message
    from rosbags.serde import SerdeError
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    store = get_typestore(Stores.ROS2_JAZZY)
    raw = serialize_message(JointState(name=["a", "b"], position=[1.0, 2.0], velocity=[3.0, 4.0]))
    with pytest.raises(SerdeError):
        store.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    msg = decode_cdr(store, raw, "sensor_msgs/msg/JointState")
    assert list(msg.name) == ["a", "b"] and list(msg.position) == [1.0, 2.0] and len(msg.effort) == 0
    traj = JointTrajectory(joint_names=["a"], points=[JointTrajectoryPoint(positions=[float(k)]) for k in range(3)])
    for k, pt in enumerate(traj.points):
        pt.time_from_start.sec = k
    back = decode_cdr(store, serialize_message(traj), "trajectory_msgs/msg/JointTrajectory")
    assert [list(p.positions) for p in back.points] == [[0.0], [1.0], [2.0]]
    assert [p.time_from_start.sec for p in back.points] == [0, 1, 2]
    full = serialize_message(JointState(name=["a"], position=[1.0], velocity=[2.0], effort=[3.0]))
    assert list(decode_cdr(store, full, "sensor_msgs/msg/JointState").effort) == [3.0]  # rosbags path


def test_frame_times_and_current_path():
    assert render.frame_times(0, 600_000_000, 50).tolist() == [k * 20_000_000 for k in range(31)]
    assert len(render.frame_times(1_000_000, 20_000_000, 50)) == 1
    assert len(render.frame_times(5, 4, 50)) == 0
    p1 = render.HeldPath(np.zeros((2, 3)), 100, 200)
    p2 = render.HeldPath(np.ones((2, 3)), 300, None)
    assert render.current([p1, p2], 50, 0) is None
    assert render.current([p1, p2], 150, 0) is p1
    assert render.current([p1, p2], 250, 0) is None and render.current([p1, p2], 250, 60) is p1
    assert render.current([p1, p2], 10**12, 0) is p2
