"""Several pucks in one cell (juggling): the default model stays the single-puck one, text
for text; a two-puck model has a body per puck with its own rest position and colour, the
pucks fly their parabolas independently of each other and bounce off each other."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from volley_description.cell import load_cell, load_cell_params
from volley_description.mjcf import DEFAULT_PUCKS, build_mjcf, puck_rest_positions, puck_rgba, validate_pucks

TWO = ("puck", "puck2")
FREE = {"puck": {"linear_damping": 0.0, "angular_damping": 0.0}}


def test_default_is_the_single_puck_model_text_for_text(cell_path):
    params = load_cell_params(cell_path)
    default = build_mjcf(params)
    assert DEFAULT_PUCKS == ("puck",)
    assert build_mjcf(params, pucks=("puck",)) == default
    assert build_mjcf(params, ["puck"]) == default
    committed = Path(__file__).resolve().parents[1] / "mjcf" / "cell.xml"
    assert committed.read_text(encoding="utf-8") == default
    assert "puck2" not in default and default.count('<body name="puck"') == 1


def test_default_model_sizes_are_the_single_puck_ones(cell):
    m = cell.model
    # Single-puck cell: 3 puck dofs + 2 x 3 arm joints; world + puck + 2 x (base + 3 links).
    assert (m.nq, m.nv, m.nbody, m.njnt, m.ngeom, m.npair, m.nu) == (9, 9, 10, 9, 19, 7, 6)
    assert cell.pucks == ("puck",)
    assert cell.puck_qpos.tolist() == [0, 1, 2] and cell.puck_dof.tolist() == [0, 1, 2]
    idx = cell.puck_index("puck")
    assert idx.qpos.tolist() == [0, 1, 2] and idx.rest == tuple(cell.params["puck"]["initial_position"])
    with pytest.raises(ValueError, match="puck2"):
        cell.puck_index("puck2")


def test_two_puck_model(cell_path):
    cell = load_cell(cell_path, pucks=TWO)
    m = cell.model
    assert cell.pucks == TWO
    assert (m.nq, m.nv, m.nbody, m.ngeom, m.nu) == (12, 12, 11, 22, 6)
    for name in TWO:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0
        for j in ("x", "y", "yaw"):
            assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_{j}") >= 0
        for g in ("collision", "visual", "stripe"):
            assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{name}_{g}") >= 0
    a, b = cell.puck_index("puck"), cell.puck_index("puck2")
    assert not set(a.qpos) & set(b.qpos) and not set(a.dof) & set(b.dof)
    assert a.qpos.tolist() == cell.puck_qpos.tolist()  # puck_qpos: the first puck
    # Same physical spec.
    body = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in TWO}
    assert m.body_mass[body["puck"]] == m.body_mass[body["puck2"]] == cell.params["puck"]["mass"]
    np.testing.assert_array_equal(m.body_inertia[body["puck"]], m.body_inertia[body["puck2"]])
    np.testing.assert_array_equal(m.dof_damping[a.dof], m.dof_damping[b.dof])
    # Distinct colours.
    vis = {n: m.geom_rgba[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{n}_visual")] for n in TWO}
    assert not np.allclose(vis["puck"], vis["puck2"])
    np.testing.assert_allclose(vis["puck2"], puck_rgba(1), atol=1e-7)
    # Contact pairs: each puck with 4 boards + net + 2 paddles, and the puck-puck pair with
    # the board parameters.
    assert m.npair == 2 * 7 + 1
    geom = {i: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(m.ngeom)}
    pairs = {frozenset((geom[m.pair_geom1[k]], geom[m.pair_geom2[k]])): k for k in range(m.npair)}  # any order
    for name in TWO:
        for other in ("board_bottom", "board_top", "board_left", "board_right", "net", "left_paddle", "right_paddle"):
            assert frozenset((f"{name}_collision", other)) in pairs
    pp = pairs[frozenset(("puck_collision", "puck2_collision"))]
    board = pairs[frozenset(("puck_collision", "board_bottom"))]
    np.testing.assert_array_equal(m.pair_solref[pp], m.pair_solref[board])
    np.testing.assert_array_equal(m.pair_solimp[pp], m.pair_solimp[board])
    np.testing.assert_array_equal(m.pair_friction[pp], m.pair_friction[board])
    # Rest positions: the first at initial_position, puck2 mirrored across the net; both in
    # qpos0 already (mj_resetData keeps them apart) and in make_data.
    rest = puck_rest_positions(cell.params, TWO)
    assert rest["puck"] == tuple(cell.params["puck"]["initial_position"])
    assert rest["puck2"] == (-rest["puck"][0], rest["puck"][1])
    data = cell.make_data()
    for name in TWO:
        idx = cell.puck_index(name)
        assert tuple(data.qpos[idx.qpos[:2]]) == pytest.approx(rest[name], abs=1e-15)
        np.testing.assert_allclose(data.xpos[body[name]][:2], rest[name], atol=1e-15)
    raw = mujoco.MjData(m)
    np.testing.assert_allclose(raw.qpos[b.qpos[:2]], rest["puck2"], atol=1e-15)


@pytest.mark.parametrize(
    "bad",
    [
        [],
        ["puck", "puck"],
        ["Puck"],
        ["2puck"],
        ["puck-2"],
        ["puck", ""],
        "puck",
        ["puck", "puck2", "puck3", "puck4", "puck5"],
    ],
)
def test_bad_puck_lists_are_refused(cell_path, bad):
    with pytest.raises(ValueError, match="puck"):
        load_cell(cell_path, pucks=bad)


def test_validate_pucks_keeps_the_order():
    assert validate_pucks(["puck2", "puck"]) == ("puck2", "puck")
    assert validate_pucks(("a_1",)) == ("a_1",)


def _fly(cell, data, steps):
    """Step with the arms held at rest; (positions per puck (steps, 2), contacts seen)."""
    rest = {r: data.qpos[idx.qpos].copy() for r, idx in cell.arms.items()}
    out = {n: [] for n in cell.pucks}
    ncon = 0
    for _ in range(steps):
        for n in cell.pucks:
            out[n].append(data.qpos[cell.puck_index(n).qpos[:2]].copy())
        for r, idx in cell.arms.items():
            data.qpos[idx.qpos] = rest[r]
            data.qvel[idx.dof] = 0.0
        mujoco.mj_step(cell.model, data)
        ncon = max(ncon, data.ncon)
    return {n: np.array(v) for n, v in out.items()}, ncon


def _place(cell, data, name, xy, v):
    idx = cell.puck_index(name)
    data.qpos[idx.qpos] = [*xy, 0.0]
    data.qvel[idx.dof] = [*v, 0.0]


def test_two_pucks_fly_free_parabolas_independently(cell_path):
    two = load_cell(cell_path, FREE, pucks=TWO)
    one = load_cell(cell_path, FREE)
    d2, d1 = two.make_data(), one.make_data()
    _place(two, d2, "puck", (-0.6, 0.6), (1.0, 2.0))
    _place(two, d2, "puck2", (0.4, 0.9), (0.3, 1.0))
    _place(one, d1, "puck", (-0.6, 0.6), (1.0, 2.0))
    mujoco.mj_forward(two.model, d2)
    mujoco.mj_forward(one.model, d1)
    paths, ncon = _fly(two, d2, 1000)
    alone, _ = _fly(one, d1, 1000)
    assert ncon == 0, "both pucks must fly free"
    assert np.min(np.hypot(*(paths["puck"] - paths["puck2"]).T)) > 0.2
    ts = np.arange(1000) * two.model.opt.timestep
    g = two.gravity_in_plane
    for name, (x0, y0), (vx, vy) in [("puck", (-0.6, 0.6), (1.0, 2.0)), ("puck2", (0.4, 0.9), (0.3, 1.0))]:
        xs, ys = paths[name].T
        cy, cx = np.polyfit(ts, ys, 2), np.polyfit(ts, xs, 1)
        assert np.abs(np.polyval(cy, ts) - ys).max() < 1e-3 and np.abs(np.polyval(cx, ts) - xs).max() < 1e-3
        assert abs(-2 * cy[0] - g) < 1e-3 * g, name
        assert cx[0] == pytest.approx(vx, abs=1e-3) and cy[1] == pytest.approx(vy, abs=2e-3)
    # The first puck flies exactly as it does in the single-puck cell.
    np.testing.assert_allclose(paths["puck"], alone["puck"], atol=1e-12, rtol=0)


def test_two_pucks_collide_and_bounce(cell_path):
    """Head-on along x at 2 m/s onto a puck at rest (both falling alike in y): momentum is
    conserved and the restitution is about the board's (the pair uses its parameters)."""
    cell = load_cell(cell_path, FREE, pucks=TWO)
    data = cell.make_data()
    _place(cell, data, "puck", (-0.4, 0.9), (2.0, 0.0))
    _place(cell, data, "puck2", (0.2, 0.9), (0.0, 0.0))
    mujoco.mj_forward(cell.model, data)
    a, b = cell.puck_index("puck"), cell.puck_index("puck2")
    touched = False
    for _ in range(600):
        mujoco.mj_step(cell.model, data)
        touched |= data.ncon > 0
        if touched and data.ncon == 0:
            break
    assert touched and data.ncon == 0, "the pucks never met, or never parted"
    v1, v2 = data.qvel[a.dof], data.qvel[b.dof]
    e = (v2[0] - v1[0]) / 2.0
    p = v1[0] + v2[0]
    print(f"\npuck-puck: v after {v1[0]:+.4f} / {v2[0]:+.4f} m/s, e = {e:.3f}, momentum ratio {p / 2.0:.4f}")
    assert p == pytest.approx(2.0, rel=0.02)
    assert 0.65 <= e <= 0.95
    assert v2[0] > v1[0] >= 0.0
    # Head-on: no sideways kick, and both keep falling alike.
    assert abs(v1[1] - v2[1]) < 1e-3 and abs(v1[2]) < 0.5 and abs(v2[2]) < 0.5
