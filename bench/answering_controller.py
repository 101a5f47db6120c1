"""A minimal controller process for bench/sim_rtf.py: answers every /<robot>/joint_states
with a gravity-compensation torque (Pinocchio, the same arm model the real controller
uses) stamped with the state's stamp, so the lockstep sim measures its own and the
middleware's cost rather than a control law's.

    python bench/answering_controller.py left --ros-args ...
"""

import sys

import numpy as np
import pinocchio as pin
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from volley_description import joint_names, load_cell
from volley_description.arm_model import build_arm_model
from volley_common.node_runtime import command_qos, run_node


class AnsweringController(Node):
    def __init__(self, robot: str):
        super().__init__(f"answering_controller_{robot}")
        arm = build_arm_model(load_cell(), robot)
        self.model, self.data = arm.model, arm.data()
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(JointState, f"/{robot}/effort_command", command_qos())
        self.msg = JointState(name=joint_names(robot))
        self.create_subscription(JointState, f"/{robot}/joint_states", self.on_state, qos)

    def on_state(self, state: JointState) -> None:
        tau = pin.computeGeneralizedGravity(self.model, self.data, np.asarray(state.position))
        self.msg.header.stamp = state.header.stamp
        self.msg.effort = tau.tolist()
        self.pub.publish(self.msg)


def main() -> int:
    robot = sys.argv[1]
    return run_node(lambda: AnsweringController(robot), f"answering_controller_{robot}", sys.argv)


if __name__ == "__main__":
    raise SystemExit(main())
