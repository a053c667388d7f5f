"""sim_node + policy_node (+ optionally learner_node): the policy drives the robot, /switch_task swaps heads.

    ros2 launch ssrl_ros closed_loop.launch.py checkpoint:=runs/main-bench/checkpoints/latest.pt mode:=realtime
    ros2 launch ssrl_ros closed_loop.launch.py learn:=true bags:=bags/cheetah-vel/mr   # serve while learning

The policy node serves /switch_task; the simulator follows /active_task.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    config = os.path.join(get_package_share_directory("ssrl_ros"), "config")
    arg = LaunchConfiguration
    return LaunchDescription([
        DeclareLaunchArgument("family", default_value="cheetah-vel"),
        DeclareLaunchArgument("mode", default_value="realtime"),
        DeclareLaunchArgument("checkpoint", default_value=""),
        DeclareLaunchArgument("sequence_file", default_value="", description="the learner's task sequence JSON"),
        DeclareLaunchArgument("learn", default_value="false"),
        DeclareLaunchArgument("bags", default_value="bags/cheetah-vel/mr"),
        Node(package="ssrl_ros", executable="sim_node", name="sim_node", output="screen",
             parameters=[os.path.join(config, "sim.yaml"),
                         {"family": arg("family"), "mode": arg("mode"), "serve_switch_task": False,
                          "sequence_file": arg("sequence_file")}]),
        Node(package="ssrl_ros", executable="policy_node", name="policy_node", output="screen",
             parameters=[os.path.join(config, "policy.yaml"), {"checkpoint": arg("checkpoint")}]),
        Node(package="ssrl_ros", executable="learner_node", name="learner_node", output="screen",
             condition=IfCondition(arg("learn")),
             parameters=[os.path.join(config, "learner.yaml"), {"bags": arg("bags")}]),
    ])
