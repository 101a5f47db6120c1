"""The data behind ``volley report`` (issue #7): read a bag of the cell and compute each figure's
series. No plotting and no rclpy node here; ``report.py`` draws what these functions return.
This module is the one the others import from; the work is done in ``report_records`` (the
records and the figures' topics), ``report_reading`` (reading and decoding), ``report_plans``
(plans in force, torques, tracking, Fig. 8) and ``report_rally`` (puck, compute, timeline).

Reading (:func:`read_bag`): rosbags' rosbag2 Reader; each message is decoded with rosbags'
Jazzy typestore (``deserialize_cdr``) or, for a type whose CDR rosbags rejects, with rclpy's
own type support from then on (rmw_fastrtps pads after an empty sequence of 8-byte elements,
e.g. a JointState without positions -- every effort_command -- which rosbags does not; see
``bags.decode_cdr``). Every time is the message's header stamp (sim time, seconds): the
bag's log times are receive times (wall clock by default, ``bag_recorder``) and are ignored.

Figures and the topics they need (``<r>`` = each robot found in the bag; ``<p>`` = each puck
found in the bag, the ``<p>`` of every ``/sim/<p>/ground_truth``, ``puck`` first, then the
others sorted):

=========  ==================================================  ============================================
figure     needs                                               what (paper)
=========  ==================================================  ============================================
hits       /<r>/feasibility, /<r>/joint_trajectory             task-space path per hit, original vs deformed
                                                               (Fig. 8); uses /<r>/joint_states and
                                                               /<r>/hit_request when present
torques    /<r>/effort_command, /<r>/feasibility               commanded torques vs the certified enclosure
                                                               per interval (Figs. 14-16)
tracking   /<r>/tracking_error, /<r>/feasibility               |e|, |ė| vs the certified bounds (eq. 30)
puck       /sim/puck/ground_truth, /<r>/puck_prediction        predicted vs actual path of every puck, hit
                                                               points (uses /sim/<p>/ground_truth,
                                                               /<r>/<p>/puck_prediction for the pucks after
                                                               the first, /<r>/hit_request, /<r>/joint_states)
compute    /<r>/feasibility                                    planner compute times (Fig. 17)
timeline   /sim/puck/set_state, /referee/score                 throws, requests, plans, hits, returns, faults
                                                               (uses /sim/<p>/set_state: every puck's throws)
=========  ==================================================  ============================================

A per-robot figure is made for the robots that have its topics (the others are named in the
figure's notes); a figure none of whose robots (or whose global topics) are in the bag is
*missing*: ``volley report`` still makes every other figure and then exits with code 1
naming the missing topics.

Rules shared with the referee (volley_referee.torque_audit, "Torque check"): a later ``execute`` plan
replaces the earlier one from its t_start on (a ``stop`` publishes no motion); a sample
stamped t in [t_start, t_final] of the plan in force is checked against the interval of the
plan's ``bounds.t`` edges containing t (on an edge: the later interval; the last edge belongs
to the last interval).

Fig. 8's original motion: the motion database's stored motion ``motion_id`` re-timed as
Algorithm 1 does (volley_planner.algorithm1.algorithm1, "Timing"): phase 1, [0, t_h^o], affinely onto
[motion start, t_hit], phase 2, [t_h^o, t_f^o], onto [t_hit, t_final]. The motion start is
t_start for a swing from rest, or -- re-deformation mid-motion -- the motion start of the
previous executed plan when this plan starts before that plan's hit and while it is still
running (online_planner.OnlinePlanner.decide; the request time stands for the planner's
"now"). The deformed path is the forward kinematics of the published joint_trajectory
positions, the actual one that of the joint states; all in the robot's base frame
(x, y, φ), the right arm in its own mirrored base frame with the same database.

The actual hit (puck figure) is the closest approach: within t_hit ± ``HIT_WINDOW`` the
ground-truth sample at which the puck centre is nearest to the measured paddle centre
(forward kinematics of the joint states in the table frame). The requested hit point is the
puck centre touching the requested paddle pose's face: paddle centre + (puck radius +
paddle half thickness) · face normal (strategy.puck_position_at_hit). With several pucks a
hit request belongs to the puck whose ground truth passes
nearest to the requested hit point within t_hit ± ``HIT_WINDOW`` (:func:`hit_puck`), and its
actual hit is looked for on that puck's ground truth (bags recorded before the per-puck
``/<robot>/<puck>/hit_request`` topics have every request on ``/<robot>/hit_request``).

Several pucks: ``BagData.puck``, ``predictions`` (robot -> list) and ``set_states`` stay the
first puck's; ``pucks`` (name -> Series), ``puck_predictions`` ((robot, puck) -> list) and
``puck_set_states`` (name -> list) hold every puck's, the first included.
"""

from __future__ import annotations

from .report_plans import (
    assign_plans,
    executed,
    hits_data,
    interval_index,
    original_path,
    superseded,
    torque_data,
    tracking_data,
)
from .report_rally import HIT_WINDOW, LANES, compute_data, hit_puck, puck_data, sim_span, timeline_data
from .report_reading import motion_starts, parse_plan, read_bag
from .report_records import ALL_FIGURE_TOPICS, FIGURES, ROBOTS, ReportError, prediction_topic, puck_names
from .report_records import BagData, Plan, Prediction, Series, Trajectory

_motion_starts = motion_starts  # the name the tests know

__all__ = [
    "ALL_FIGURE_TOPICS",
    "BagData",
    "FIGURES",
    "HIT_WINDOW",
    "LANES",
    "Plan",
    "Prediction",
    "ROBOTS",
    "ReportError",
    "Series",
    "Trajectory",
    "assign_plans",
    "compute_data",
    "executed",
    "hit_puck",
    "hits_data",
    "interval_index",
    "motion_starts",
    "original_path",
    "parse_plan",
    "prediction_topic",
    "puck_data",
    "puck_names",
    "read_bag",
    "sim_span",
    "superseded",
    "timeline_data",
    "torque_data",
    "tracking_data",
]
