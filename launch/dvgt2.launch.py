# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Launch dvgt2_node with a camera preset, optionally with RViz.

    ros2 launch dvgt2_ros dvgt2.launch.py checkpoint:=/path/dvgt2.pt
    ros2 launch dvgt2_ros dvgt2.launch.py preset_file:=openscene.yaml use_sim_time:=true rviz:=true

Needs a full ROS 2 Jazzy install (launch and launch_ros are not on PyPI).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    """Describe the node (and RViz) with the launch arguments below."""
    share = get_package_share_directory('dvgt2_ros')
    preset_file = LaunchConfiguration('preset_file')
    params_file = PythonExpression(["'", os.path.join(share, 'config', ''), "' + '", preset_file,
                                    "'"])
    return LaunchDescription([
        DeclareLaunchArgument('preset_file', default_value='nuscenes.yaml',
                              description='parameter file in share/dvgt2_ros/config'),
        DeclareLaunchArgument('checkpoint', default_value='',
                              description='official DVGT-2 checkpoint; empty = untrained tiny'),
        DeclareLaunchArgument('device', default_value='auto'),
        DeclareLaunchArgument('use_sim_time', default_value='false'),
        DeclareLaunchArgument('rviz', default_value='false'),
        Node(package='dvgt2_ros', executable='dvgt2_node', name='dvgt2', output='screen',
             parameters=[params_file, {
                 'checkpoint': LaunchConfiguration('checkpoint'),
                 'device': LaunchConfiguration('device'),
                 'use_sim_time': LaunchConfiguration('use_sim_time')}]),
        Node(package='rviz2', executable='rviz2', name='rviz2', output='screen',
             arguments=['-d', os.path.join(share, 'rviz', 'dvgt2.rviz')],
             parameters=[{'use_sim_time': LaunchConfiguration('use_sim_time')}],
             condition=IfCondition(LaunchConfiguration('rviz'))),
    ])
