# The volley cell (DESIGN.md §4): the one source of truth for geometry, masses, inertias
# and limits. volley_description.mjcf builds the MuJoCo model from this file and
# volley_description.arm_model builds each arm's Pinocchio model from that MuJoCo model,
# so the simulator and the planner/controller can never disagree.
# Units SI, angles rad. Frame `table`: origin at the middle of the bottom board, x towards
# the right robot, y up the slope, z out of the surface.
table:
  tilt_deg: 15.0            # alpha; in-plane gravity g*sin(alpha) = 2.539 m/s^2
  gravity: 9.81
  width: 2.4                # playing surface x in [-width/2, width/2]
  length: 1.6               # playing surface y in [0, length]
  board_thickness: 0.04
  board_height: 0.05
  net_height: 0.35          # net at x = 0 from the bottom board up to this y
  net_thickness: 0.02
  surface_z: 0.0125         # height of the puck and paddle plane above the surface

# Two mirrored planar 3R arms hanging from the top (up-slope) board. Base frame
# `<robot>_base`: x points down the slope, y points towards the net, z = x cross y (out of
# the surface for left, into it for right), so the same joint angles give mirrored
# motions and the paper's example (Sec. V-D) is a return stroke towards the net.
arm:
  base_y: 1.6               # both bases sit on the top board line
  base_x_offset: 1.0        # |x| of each base: left at -1.0, right at +1.0
  link_lengths: [0.7, 0.6, 0.2]   # joint1->joint2, joint2->joint3, joint3->paddle centre
  link_masses: [1.5, 1.0, 0.4]
  link_com: [0.35, 0.30, 0.15]    # centre of mass along each link's x axis
  link_izz: [0.0625, 0.031, 0.0045]   # inertia about the link's z axis at the COM
  link_radius: [0.03, 0.025, 0.02]    # visual capsules
  armature: [0.005, 0.005, 0.002]     # reflected rotor inertia per joint (kg m^2)
  viscous_friction: [0.05, 0.05, 0.02] # N m s/rad, the F(q, qdot) of eq. 21
  joint_range: [[-1.6, 1.6], [-2.8, 2.8], [-2.8, 2.8]]
  tau_nom: 18.4             # nominal torque per joint (paper), Nm
  # The sim's stand-in for a drive's brake once an arm's controller is gone: computed torque
  # (MuJoCo's own M and bias) holding the position of that moment, critically damped (1/s^2, 1/s).
  brake_kp: 100.0
  brake_kv: 20.0
  paddle_half_size: [0.08, 0.008, 0.02]  # flat paddle along link 3; hits with its +y face
  rest_task: [1.3, 0.3, 0.7853981633974483]   # paddle (x, y, phi) at rest, base frame
  elbow_sign: 1             # IK branch: +1 keeps the elbow on the board side

puck:
  radius: 0.035
  half_height: 0.01
  mass: 0.03
  linear_damping: 0.05      # 1/s: velocity decays as exp(-c t) on the air cushion
  angular_damping: 0.05     # 1/s for the yaw spin
  initial_position: [-0.1, 0.036]   # /sim/reset: lying on the bottom board by the net, clear of both arms
  # Rest positions (/sim/reset) of the second, third, ... puck of a cell with several pucks
  # (load_cell(pucks=...), the sim's `pucks` parameter), in that list's order: the second
  # ("puck2") mirrors the first across the net; all lie on the bottom board, clear of the arms.
  extra_initial_positions: [[0.1, 0.036], [-0.3, 0.036], [0.3, 0.036]]

# Coefficients of restitution the planner's impact model uses. MuJoCo has no restitution
# parameter; contact.* below are solref/solimp values calibrated so that MuJoCo reproduces
# these (volley_description.calibrate_restitution; physics test in test/test_physics.py).
restitution:
  board: 0.8
  paddle: 0.7
friction:
  board: 0.1
  paddle: 0.3
# solimp dmin = dmax: constant impedance, i.e. a linear spring-damper, so e does not depend
# on the impact speed. timeconst sets the steps in contact (~pi*timeconst*dampratio/dt:
# 9 board, 15 paddle) and hence the scatter of e with the arrival phase (-1.4/+3.8 % board,
# +-2.5 % paddle) against the penetration (board 3.9 mm, paddle 5.9 mm at 1.5 m/s).
# The dampratios are written by `calibrate_restitution --write`.
contact:
  timeconst: 0.04
  solimp: [0.99, 0.99, 0.001, 0.5, 2.0]
  board_dampratio: 0.0739
  paddle_dampratio: 0.1207
timestep: 0.001
