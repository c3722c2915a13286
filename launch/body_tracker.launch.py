# SPDX-License-Identifier: BSD-3-Clause
"""Launch the replay, the synchronizer and the tracker (a ROS 2 install with launch_ros).

    ros2 launch body_tracker body_tracker.launch.py calibration:=/path/calibration.yaml \
        initial_pose:=/path/init.csv bag:=/path/bag [config:=/path/tracker.yaml] \
        [cameras:="[a, b, c]"]

``cameras`` defaults to the calibration's three MoBo cameras.  With ``bag:=''`` no replay
is started (live cameras: remap their topics onto ``<camera>/image_raw``).  The tracker
reads the calibration file, then ``config`` (default: the installed
config/tracker.yaml).  The replay waits for the synchronizer and the synchronizer for
the tracker, so no frame is played before the graph is connected.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    share = get_package_share_directory("body_tracker")
    calibration = LaunchConfiguration("calibration")
    bag = LaunchConfiguration("bag")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "calibration", description="calibration parameter file (formats.md section 2)"
            ),
            DeclareLaunchArgument(
                "initial_pose", description="joints CSV holding the initial pose"
            ),
            DeclareLaunchArgument(
                "bag", default_value="", description="rosbag2 bag to replay ('' : live cameras)"
            ),
            DeclareLaunchArgument(
                "config",
                default_value=os.path.join(share, "config", "tracker.yaml"),
                description="tracker parameter file",
            ),
            DeclareLaunchArgument(
                "cameras",
                default_value="[vr03_7, vr05_7, vr07_7]",
                description="camera names, as in the calibration",
            ),
            Node(
                package="body_tracker",
                executable="synchronizer",
                name="synchronizer",
                output="screen",
                parameters=[
                    {"cameras": LaunchConfiguration("cameras"), "wait_for_subscribers": 1}
                ],
            ),
            Node(
                package="body_tracker",
                executable="tracker",
                name="tracker",
                output="screen",
                parameters=[
                    calibration,
                    LaunchConfiguration("config"),
                    {"initial_pose": LaunchConfiguration("initial_pose")},
                ],
            ),
            Node(
                package="body_tracker",
                executable="replay",
                name="replay",
                output="screen",
                condition=IfCondition(PythonExpression(["'", bag, "' != ''"])),
                parameters=[{"bag": bag, "wait_for_subscribers": 1}],
            ),
        ]
    )
