"""The volley cell for a real ROS 2 Jazzy install:

    ros2 launch volley_bringup cell.launch.py sync:=lockstep scenario:=default

The nodes come from volley_bringup.cells.cell_nodes(), the same data `volley launch cell`
and the integration tests start, so this file never lists nodes or parameters itself.
(`launch` is not installable in the pip environment; there use `volley launch cell`.)
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from volley_bringup import cells


def _cell_actions(context):
    specs = cells.cell_nodes(
        scenario=LaunchConfiguration("scenario").perform(context),
        sync=LaunchConfiguration("sync").perform(context),
    )
    return [
        Node(
            package=spec.package,
            executable=spec.executable,
            name=spec.name,
            namespace=spec.namespace or None,
            # Same order as orchestration.NodeSpec.ros_arguments(): files, then overrides.
            parameters=[str(path) for path in spec.params_files] + ([dict(spec.parameters)] if spec.parameters else []),
            ros_arguments=list(spec.ros_args),
            output="screen",
            # A required node (the sim) ends the launch when it exits, as in `volley launch`.
            on_exit=[Shutdown(reason=f"required node {spec.label} exited")] if spec.required else None,
        )
        for spec in specs
    ]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "scenario",
                default_value="default",
                choices=list(cells.SCENARIOS),
                description="which cell graph (volley_bringup.cells.SCENARIOS)",
            ),
            DeclareLaunchArgument(
                "sync", default_value="lockstep", choices=list(cells.SYNC_MODES), description="air_table_sim sync_mode"
            ),
            OpaqueFunction(function=_cell_actions),
        ]
    )
