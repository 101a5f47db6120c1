"""``volley render`` of a two-puck run: every /sim/<name>/ground_truth in the bag is drawn,
each puck where its own ground truth puts it (the second one in its own colour). The bag
comes from a real run of AirTableSim(pucks=("puck", "puck2")), written with rosbags."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from volley_bringup import render  # noqa: E402

from render_camera import pixel, stamp  # noqa: E402  (this folder, on sys.path under pytest)

pytestmark = pytest.mark.timeout(180)
PUCKS = ("puck", "puck2")


def write_two_puck_bag(path: Path, steps: int) -> dict:
    """puck rests, puck2 is thrown; the arms are held at rest by a PD. Returns the ground
    truth per puck by stamp."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    from volley_description import joint_names
    from volley_sim.sim_core import AirTableSim, PuckState

    store = get_typestore(Stores.ROS2_JAZZY)
    sim = AirTableSim(pucks=PUCKS)
    sim.set_puck_state(PuckState(x=0.6, y=0.9, yaw=0.0, vx=-1.4, vy=0.5, wz=0.0), "puck2")
    rest = {r: sim.cell.rest_q(r) for r in ("left", "right")}
    truth = {n: {} for n in PUCKS}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}

        def write(topic, msgtype, msg, t_ns):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], t_ns, serialize_message(msg))

        for _ in range(steps + 1):
            t = sim.time_ns
            for r in ("left", "right"):
                q, qd = sim.arm_state(r)
                js = JointState(name=joint_names(r), position=[float(v) for v in q], velocity=[float(v) for v in qd])
                stamp(js.header.stamp, t)
                write(f"/{r}/joint_states", "sensor_msgs/msg/JointState", js, t)
                sim.apply_effort(r, 400.0 * (rest[r] - q) - 40.0 * qd)
            for n in PUCKS:
                s = sim.puck_state(n)
                od = Odometry()
                od.header.frame_id, od.child_frame_id = "table", n
                stamp(od.header.stamp, t)
                od.pose.pose.position.x, od.pose.pose.position.y = s.x, s.y
                od.pose.pose.orientation.z, od.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
                write(f"/sim/{n}/ground_truth", "nav_msgs/msg/Odometry", od, t)
                truth[n][t] = s
            sim.step()
    return truth


def test_both_pucks_are_drawn_where_their_ground_truths_put_them(tmp_path):
    import mujoco
    from PIL import Image

    from volley_description import load_cell

    bag = tmp_path / "juggle"
    truth = write_two_puck_bag(bag, steps=400)
    rec = render.read_bag(bag, render.CellGeometry(load_cell()))
    assert list(rec.pucks) == list(PUCKS) and rec.puck is rec.pucks["puck"]
    out = tmp_path / "frames"
    res = render.render_bag(bag, out, fps=50, width=640, height=480, progress=False, label=False)
    assert res.kind == "frames" and res.frames == 21
    frames = [np.asarray(Image.open(p).convert("RGB")).astype(int) for p in sorted(out.glob("frame_*.png"))]
    cell = load_cell(pucks=PUCKS)
    d = cell.make_data()
    mujoco.mj_forward(cell.model, d)
    r, z = cell.params["puck"]["radius"], cell.params["table"]["surface_z"]

    def px(name, k):
        s = truth[name][k * 20_000_000]
        return pixel(cell, d, 640, 480, (s.x - 0.5 * r * math.sin(s.yaw), s.y + 0.5 * r * math.cos(s.yaw), z))

    def patch(img, uv):
        u, v = uv
        return img[v - 1 : v + 2, u - 1 : u + 2].reshape(-1, 3).mean(axis=0)

    def purple(c):
        return c[0] > c[1] + 25 and c[2] > c[1] + 25

    a, b = 2, 18
    assert math.hypot(*np.subtract(px("puck2", a), px("puck2", b))) > 30, "puck2 should have moved across the image"
    for k in (a, b):
        assert purple(patch(frames[k], px("puck2", k))), f"frame {k}: no puck2 where its ground truth puts it"
        assert patch(frames[k], px("puck", k)).mean() < 140, f"frame {k}: no (black) puck at its rest position"
    assert patch(frames[a], px("puck2", b)).mean() > 200 and patch(frames[b], px("puck2", a)).mean() > 200, (
        "puck2 drawn where it was not"
    )
