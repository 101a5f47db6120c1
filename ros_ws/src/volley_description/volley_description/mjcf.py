"""Build the MuJoCo MJCF model of the volley cell from ``config/cell.yaml``.

The MJCF is generated, not hand-kept, so that every number (tilt, masses, inertias,
limits, contact calibration) lives in exactly one place: cell.yaml. ``mjcf/cell.xml`` in
the package is this function's output for the default cell, kept for people who want to
open the model in MuJoCo's viewer; a test checks it is current.

Modelling choices (DESIGN.md §4):
- The table surface is the world x-y plane; the tilt enters only through gravity
  ``(0, -g sin a, -g cos a)``. The puck floats on air, so it has slide joints in x and y and
  a yaw hinge and never touches the surface; the normal gravity component only loads the
  (absent) air cushion. The arms' joint axes are normal to the surface, so they feel only
  the in-plane part too.
- Collisions are explicit ``<pair>`` elements (puck with each board, the net and each
  paddle), so each pair carries its own calibrated solref (restitution) and friction
  instead of MuJoCo's per-geom mixing. Arm links are visual only.
- The puck's collision geom is a sphere centred in the paddle plane: in a planar contact
  it behaves like the disc's rim, and sphere-box contacts are MuJoCo's most robust.
- Several pucks (``build_mjcf(cell, pucks=("puck", "puck2"))``, for juggling): one body per
  name, all with cell.yaml's ``puck:`` spec, each with its own rest position
  (``puck_rest_positions``) and colour, contact pairs of every puck with every board, the
  net and each paddle, and a pair for every two pucks. The default ``pucks=("puck",)`` gives
  exactly the single-puck model (same XML text).
"""

from __future__ import annotations

import math
import re

ROBOTS = ("left", "right")
#: The puck names of the default cell: one puck, ``puck``.
DEFAULT_PUCKS = ("puck",)
PUCK_NAME = re.compile(r"[a-z][a-z0-9_]*")
# Visual colour per puck, in the order of the puck list (then repeating): the first puck is
# black (as in the single-puck cell), the second purple, clear of the arms' orange and blue
# and the green predictions.
_PUCK_RGBA = ((0.05, 0.05, 0.05, 1.0), (0.5, 0.1, 0.6, 1.0), (0.1, 0.5, 0.45, 1.0), (0.6, 0.5, 0.05, 1.0))

# Base-frame orientation in the table frame, as MuJoCo quaternions (w, x, y, z).
# left: x_base = -y_table, y_base = +x_table (towards the net), z_base = +z_table.
# right: x_base = -y_table, y_base = -x_table (towards the net), z_base = -z_table.
_BASE_QUAT = {
    "left": (math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5)),
    "right": (0.0, math.sqrt(0.5), -math.sqrt(0.5), 0.0),
}


def _v(*xs) -> str:
    return " ".join(f"{float(x):.12g}" for x in xs)


def base_position(cell: dict, robot: str) -> tuple[float, float, float]:
    """Position of ``<robot>_base`` in the table frame."""
    arm, table = cell["arm"], cell["table"]
    sign = -1.0 if robot == "left" else 1.0
    return (sign * arm["base_x_offset"], arm["base_y"], table["surface_z"])


def base_quaternion(robot: str) -> tuple[float, float, float, float]:
    """Orientation of ``<robot>_base`` in the table frame, MuJoCo order (w, x, y, z)."""
    return _BASE_QUAT[robot]


def _arm_xml(cell: dict, robot: str) -> str:
    arm = cell["arm"]
    L, m, com, izz = arm["link_lengths"], arm["link_masses"], arm["link_com"], arm["link_izz"]
    rad, arma, fric, rng = arm["link_radius"], arm["armature"], arm["viscous_friction"], arm["joint_range"]
    hx, hy, hz = arm["paddle_half_size"]
    bx, by, bz = base_position(cell, robot)
    rgba = "0.85 0.35 0.2 1" if robot == "left" else "0.2 0.45 0.85 1"
    parent_offsets = [0.0, L[0], L[1]]
    out = [
        f'    <body name="{robot}_base" pos="{_v(bx, by, bz)}" quat="{_v(*base_quaternion(robot))}">',
        f'      <geom name="{robot}_mount" type="cylinder" size="0.05 0.02" rgba="0.3 0.3 0.3 1" '
        'contype="0" conaffinity="0"/>',
    ]
    indent = "      "
    for i in range(3):
        j = i + 1
        # Diagonal inertia at the COM: only izz matters for a planar arm, the others are
        # made physically consistent (rod about its axis, rod about the other axis).
        ixx = 0.5 * m[i] * rad[i] ** 2
        iyy = izz[i]
        out.append(f'{indent}<body name="{robot}_link_{j}" pos="{_v(parent_offsets[i], 0, 0)}">')
        out.append(
            f'{indent}  <joint name="{robot}_joint_{j}" type="hinge" axis="0 0 1" '
            f'range="{_v(*rng[i])}" limited="true" armature="{_v(arma[i])}" '
            f'damping="{_v(fric[i])}"/>'
        )
        out.append(
            f'{indent}  <inertial pos="{_v(com[i], 0, 0)}" mass="{_v(m[i])}" diaginertia="{_v(ixx, iyy, izz[i])}"/>'
        )
        length = L[i] if i < 2 else L[2] - hx
        out.append(
            f'{indent}  <geom type="capsule" fromto="0 0 0 {_v(length, 0, 0)}" size="{_v(rad[i])}" '
            f'rgba="{rgba}" contype="0" conaffinity="0" mass="0"/>'
        )
        indent += "  "
    out.append(
        f'{indent}<geom name="{robot}_paddle" type="box" pos="{_v(L[2], 0, 0)}" '
        f'size="{_v(hx, hy, hz)}" rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0" mass="0"/>'
    )
    out.append(f'{indent}<site name="{robot}_paddle_centre" pos="{_v(L[2], 0, 0)}" size="0.01"/>')
    for _ in range(3):
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    out.append("    </body>")
    return "\n".join(out)


def _boards(cell: dict) -> list[tuple[str, tuple, tuple]]:
    t = cell["table"]
    w, l, th, bh = t["width"], t["length"], t["board_thickness"], t["board_height"]
    z = t["surface_z"]
    half = th / 2.0
    return [
        ("board_bottom", (0.0, -half, z), (w / 2 + th, half, bh / 2)),
        ("board_top", (0.0, l + half, z), (w / 2 + th, half, bh / 2)),
        ("board_left", (-w / 2 - half, l / 2, z), (half, l / 2 + th, bh / 2)),
        ("board_right", (w / 2 + half, l / 2, z), (half, l / 2 + th, bh / 2)),
    ]


def contact_solref(cell: dict, kind: str) -> tuple[float, float]:
    """(timeconst, dampratio) for puck contacts with a board/net (``board``) or a paddle."""
    c = cell["contact"]
    return (c["timeconst"], c[f"{kind}_dampratio"])


def puck_rgba(index: int) -> tuple[float, float, float, float]:
    """Visual colour of the ``index``-th puck of the puck list (0: black, 1: purple, ...)."""
    return _PUCK_RGBA[index % len(_PUCK_RGBA)]


def validate_pucks(pucks) -> tuple[str, ...]:
    """The puck names as a tuple; ValueError unless they are a non-empty list of unique
    names matching ``[a-z][a-z0-9_]*`` (they become MJCF names and ROS topic tokens)."""
    if isinstance(pucks, str):
        raise ValueError(f"pucks: expected a list of names, got the string {pucks!r}")
    names = tuple(pucks)
    if not names:
        raise ValueError("pucks: at least one puck is needed")
    bad = [n for n in names if not isinstance(n, str) or not PUCK_NAME.fullmatch(n)]
    if bad:
        raise ValueError(f"pucks: {bad} are not names of the form [a-z][a-z0-9_]*")
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"pucks: {dupes} given more than once")
    return names


def puck_rest_positions(cell: dict, pucks=DEFAULT_PUCKS) -> dict[str, tuple[float, float]]:
    """Rest position (x, y) in the table frame of each puck (what /sim/reset restores).

    The first puck lies at cell.yaml ``puck.initial_position``; the second, third, ... at
    the entries of ``puck.extra_initial_positions`` in order (the second mirrors the first
    across the net). ValueError when there are more pucks than rest positions."""
    names = validate_pucks(pucks)
    p = cell["puck"]
    spots = [tuple(p["initial_position"])] + [tuple(xy) for xy in p.get("extra_initial_positions", [])]
    if len(names) > len(spots):
        raise ValueError(
            f"pucks: {len(names)} pucks but cell.yaml has rest positions for {len(spots)} "
            "(puck.initial_position + puck.extra_initial_positions)"
        )
    return {n: (float(xy[0]), float(xy[1])) for n, xy in zip(names, spots)}


def _puck_xml(cell: dict, name: str, index: int, rest: tuple[float, float]) -> str:
    """One puck body. The first puck's body sits at the table origin (its joints' qpos is
    its position); the others' bodies sit at their rest positions with the slide joints'
    ``ref`` there, so their qpos is the table-frame position too and qpos0 (mj_resetData)
    already keeps the pucks apart."""
    t, p = cell["table"], cell["puck"]
    z = t["surface_z"]
    r, hh, mp = p["radius"], p["half_height"], p["mass"]
    # Linear damping c (1/s) of the air cushion as a joint damping b = c m (N s/m); the
    # yaw spin likewise with the disc's polar inertia.
    izz_puck = 0.5 * mp * r * r
    ixx_puck = 0.25 * mp * r * r + mp * (2 * hh) ** 2 / 12.0
    b_lin = p["linear_damping"] * mp
    b_ang = p["angular_damping"] * izz_puck
    x0, y0 = (0.0, 0.0) if index == 0 else rest
    rgba = _v(*puck_rgba(index))
    return f"""    <body name="{name}" pos="{_v(x0, y0, z)}">
      <joint name="{name}_x" type="slide" axis="1 0 0" damping="{_v(b_lin)}" ref="{_v(x0)}"/>
      <joint name="{name}_y" type="slide" axis="0 1 0" damping="{_v(b_lin)}" ref="{_v(y0)}"/>
      <joint name="{name}_yaw" type="hinge" axis="0 0 1" damping="{_v(b_ang)}" limited="false"/>
      <inertial pos="0 0 0" mass="{_v(mp)}" diaginertia="{_v(ixx_puck, ixx_puck, izz_puck)}"/>
      <geom name="{name}_collision" type="sphere" size="{_v(r)}" contype="0" conaffinity="0" group="3" mass="0"/>
      <geom name="{name}_visual" type="cylinder" size="{_v(r, hh)}" rgba="{rgba}"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="{name}_stripe" type="box" pos="{_v(r / 2, 0, hh)}" size="{_v(r / 2, 0.004, 0.001)}"
            rgba="1 1 1 1" contype="0" conaffinity="0" mass="0"/>
    </body>"""


def _contact_pairs(cell: dict, names, boards) -> list[str]:
    """The explicit contact pairs: each puck with the boards, the net and both paddles, and
    the pucks with each other."""
    solimp = _v(*cell["contact"]["solimp"])
    fb, fp = cell["friction"]["board"], cell["friction"]["paddle"]
    board_pair = f'condim="3" friction="{_v(fb, fb)}" solref="{_v(*contact_solref(cell, "board"))}" solimp="{solimp}"'
    paddle_pair = f'condim="3" friction="{_v(fp, fp)}" solref="{_v(*contact_solref(cell, "paddle"))}" solimp="{solimp}"'
    pairs = []
    for puck in names:
        for name in [b[0] for b in boards] + ["net"]:
            pairs.append(f'    <pair geom1="{puck}_collision" geom2="{name}" {board_pair}/>')
        for robot in ROBOTS:
            pairs.append(f'    <pair geom1="{puck}_collision" geom2="{robot}_paddle" {paddle_pair}/>')
    # Puck-puck contacts use the board parameters (friction, solref, solimp): the puck's
    # rim is the same material whatever it hits, and MuJoCo's solref shapes the constraint's
    # reference acceleration independently of the effective mass, so two free pucks bounce
    # with about the board's restitution (0.8); no separate calibration.
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            pairs.append(f'    <pair geom1="{a}_collision" geom2="{b}_collision" {board_pair}/>')
    return pairs


def build_mjcf(cell: dict, pucks=DEFAULT_PUCKS) -> str:
    """Return the MJCF XML string of the whole cell described by ``cell`` (cell.yaml), with
    one puck body per name in ``pucks`` (default: the single puck ``puck``)."""
    t = cell["table"]
    names = validate_pucks(pucks)
    rest = puck_rest_positions(cell, names)
    alpha = math.radians(t["tilt_deg"])
    g = t["gravity"]
    gravity = (0.0, -g * math.sin(alpha), -g * math.cos(alpha))
    z = t["surface_z"]
    w, l = t["width"], t["length"]
    boards = _boards(cell)
    board_xml = "\n".join(
        f'    <geom name="{n}" type="box" pos="{_v(*pos)}" size="{_v(*size)}" rgba="0.55 0.4 0.25 1" '
        'contype="0" conaffinity="0"/>'
        for n, pos, size in boards
    )
    net_h, net_t = t["net_height"], t["net_thickness"]
    pairs = _contact_pairs(cell, names, boards)
    puck_xml = "\n".join(_puck_xml(cell, n, i, rest[n]) for i, n in enumerate(names))
    arms = "\n".join(_arm_xml(cell, robot) for robot in ROBOTS)
    actuators = "\n".join(
        f'    <motor name="{robot}_motor_{j}" joint="{robot}_joint_{j}" gear="1" ctrllimited="true" '
        f'ctrlrange="{_v(-cell["arm"]["tau_nom"], cell["arm"]["tau_nom"])}"/>'
        for robot in ROBOTS
        for j in (1, 2, 3)
    )
    return f"""<!-- Generated by volley_description.mjcf from config/cell.yaml: edit the YAML, not this file. -->
<mujoco model="volley_cell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_v(cell["timestep"])}" gravity="{_v(*gravity)}" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <worldbody>
    <light pos="0 0.8 3" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="overhead" pos="0 0.8 3.2" xyaxes="1 0 0 0 1 0"/>
    <geom name="surface" type="box" pos="{_v(0, l / 2, -0.005)}" size="{_v(w / 2, l / 2, 0.005)}"
          rgba="0.92 0.92 0.88 1" contype="0" conaffinity="0"/>
{board_xml}
    <geom name="net" type="box" pos="{_v(0, net_h / 2, z)}" size="{_v(net_t / 2, net_h / 2, t["board_height"] / 2)}"
          rgba="0.95 0.55 0.1 1" contype="0" conaffinity="0"/>
{puck_xml}
{arms}
  </worldbody>
  <contact>
{chr(10).join(pairs)}
  </contact>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


def main(argv=None) -> int:
    """``write_mjcf [OUT] [--pucks puck puck2]``: write the default cell's MJCF (for MuJoCo's viewer)."""
    import argparse

    from .cell import default_cell_path, load_cell_params

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("out", nargs="?", default="-", help="output file, '-' for stdout")
    ap.add_argument("--cell", default=None, help="cell.yaml (default: the package's)")
    ap.add_argument("--pucks", nargs="+", default=list(DEFAULT_PUCKS), help="puck names (default: puck)")
    args = ap.parse_args(argv)
    xml = build_mjcf(load_cell_params(args.cell or default_cell_path()), pucks=args.pucks)
    if args.out == "-":
        print(xml, end="")
    else:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(xml)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
