"""volley_bringup.cell_geometry (pure, no ROS context) against the MuJoCo model it is read
from, and the Foxglove layout file that shows /cell/markers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from volley_bringup.cell_geometry import CellGeometry, GeometryInputError, HeldPath, decimate, path_end_ns
from volley_description import load_cell

LAYOUT = Path(__file__).resolve().parents[1] / "foxglove" / "cell_layout.json"


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.mark.parametrize("robot", ["left", "right"])
def test_arm_points_and_paddle_are_mujocos_forward_kinematics(cell, robot):
    geo = CellGeometry(cell)
    data = cell.make_data()
    rng = np.random.default_rng(3)
    lo, hi = np.array(cell.params["arm"]["joint_range"]).T
    for _ in range(20):
        q = rng.uniform(lo, hi)
        data.qpos[cell.arms[robot].qpos] = q
        mujoco.mj_forward(cell.model, data)
        pts = geo.arm_points(robot, q)
        body = [
            mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_BODY, f"{robot}_{n}")
            for n in ("base", "link_2", "link_3")
        ]
        site = mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_SITE, f"{robot}_paddle_centre")
        want = np.vstack([data.xpos[b] for b in body] + [data.site_xpos[site]])
        assert np.abs(pts - want).max() < 1e-12
        paddle = geo.paddle_box(robot, q)
        gid = mujoco.mj_name2id(cell.model, mujoco.mjtObj.mjOBJ_GEOM, f"{robot}_paddle")
        rot = data.geom_xmat[gid].reshape(3, 3)
        assert np.allclose(paddle.center, data.geom_xpos[gid], atol=1e-12)
        assert math.cos(paddle.yaw - math.atan2(rot[1, 0], rot[0, 0])) == pytest.approx(1.0)
        assert paddle.half_size == pytest.approx(tuple(cell.model.geom_size[gid]))
        assert np.abs(geo.paddle_path(robot, [q])[0] - data.site_xpos[site]).max() < 1e-12


def test_static_boxes_are_the_models_world_geoms(cell):
    geo = CellGeometry(cell)
    boxes = {b.name: b for b in geo.static_boxes()}
    assert set(boxes) == {"surface", "board_bottom", "board_top", "board_left", "board_right", "net"}
    t = cell.params["table"]
    assert 2 * boxes["surface"].half_size[0] == pytest.approx(t["width"])
    assert 2 * boxes["surface"].half_size[1] == pytest.approx(t["length"])
    assert 2 * boxes["net"].half_size[1] == pytest.approx(t["net_height"])
    assert [d.name for d in geo.mounts()] == ["left_mount", "right_mount"]


def test_bad_joint_messages_name_the_field(cell):
    geo = CellGeometry(cell)
    names = ["left_joint_1", "left_joint_2", "left_joint_3"]
    assert geo.joint_vector("left", names[::-1], [3.0, 2.0, 1.0]).tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(GeometryInputError) as e:
        geo.joint_vector("left", ["right_joint_1", *names[1:]], [0, 0, 0])
    assert e.value.field == "name"
    with pytest.raises(GeometryInputError) as e:
        geo.joint_vector("left", names, [0, 0])
    assert e.value.field == "position"
    with pytest.raises(GeometryInputError) as e:
        geo.joint_vector("left", names, [0, math.nan, 0])
    assert e.value.field == "position"

    class Pt:
        def __init__(self, q, t):
            self.positions = q
            self.time_from_start = type("D", (), {"sec": t, "nanosec": 0})()

    with pytest.raises(GeometryInputError) as e:
        geo.trajectory_points("left", names, [Pt([0, 0, 0], 0), Pt([0, math.inf, 0], 1)])
    assert e.value.field == "points[1].positions"
    with pytest.raises(GeometryInputError) as e:
        geo.trajectory_points("left", names, [Pt([0, 0, 0], 1), Pt([0, 0, 0], 0)])
    assert e.value.field == "points.time_from_start"
    with pytest.raises(GeometryInputError):
        geo.trajectory_points("left", names, [])


def test_decimate_and_path_times():
    pts = np.arange(1000.0).reshape(-1, 1)
    d = decimate(pts, 50)
    assert len(d) == 50 and d[0, 0] == 0 and d[-1, 0] == 999 and np.all(np.diff(d[:, 0]) > 0)
    assert decimate(pts[:10], 50) is not None and len(decimate(pts[:10], 50)) == 10
    assert path_end_ns(100, [0, 0, 0], 50) == 150  # poses without times: a horizon
    assert path_end_ns(100, [110, 120, 300], 50) == 300  # predicted times: the last one
    h = HeldPath(np.zeros((2, 3)), 100, 300)
    assert not h.visible(99, 0) and h.visible(100, 0) and h.visible(300, 0) and not h.visible(301, 0)
    assert h.visible(350, 50)


def test_foxglove_layout_shows_the_cell_topics():
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    three_d = panels["3D!cell"]
    assert three_d["followTf"] == "table" and three_d["topics"]["/cell/markers"]["visible"]
    plotted = {p["value"] for k, v in panels.items() if k.startswith("Plot!") for p in v["paths"]}
    assert {f"/{r}/tracking_error.position[{j}]" for r in ("left", "right") for j in range(3)} <= plotted
    assert {f"/left/effort_command.effort[{j}]" for j in range(3)} <= plotted
    shown = {v.get("topicPath") for k, v in panels.items() if k.split("!")[0] in ("Table", "RawMessages")}
    assert shown == {"/referee/score", "/left/feasibility"}
