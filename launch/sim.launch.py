"""Launch sim_node (and optionally recorder_node) with the parameters in config/.

    ros2 launch ssrl_ros sim.launch.py mode:=realtime record:=true output:=run.mcap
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
    return LaunchDescription([
        DeclareLaunchArgument("family", default_value="cheetah-vel"),
        DeclareLaunchArgument("mode", default_value="lockstep"),
        DeclareLaunchArgument("record", default_value="false"),
        DeclareLaunchArgument("output", default_value="recording.mcap"),
        Node(package="ssrl_ros", executable="sim_node", name="sim_node", output="screen",
             parameters=[os.path.join(config, "sim.yaml"),
                         {"family": LaunchConfiguration("family"), "mode": LaunchConfiguration("mode")}]),
        Node(package="ssrl_ros", executable="recorder_node", name="recorder_node", output="screen",
             condition=IfCondition(LaunchConfiguration("record")),
             parameters=[os.path.join(config, "recorder.yaml"), {"output": LaunchConfiguration("output")}]),
    ])
