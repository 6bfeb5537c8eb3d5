"""Launch the stability monitor with a parameter file (real ROS 2 installs).

    ros2 launch stability_monitor stability_monitor.launch.py \
        params_file:=/path/to/params.yaml use_sim_time:=false

Defaults to the package's own humanoid parameters (config/sm_humanoid.yaml).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'stability_monitor'
EXECUTABLE = 'stability_monitor_node'


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'config', 'sm_humanoid.yaml'),
            description='ROS 2 parameter file with a stability_monitor section'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (bag replay, simulation)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its relative topics'),
        Node(
            package=PACKAGE,
            executable=EXECUTABLE,
            name='stability_monitor',
            namespace=LaunchConfiguration('namespace'),
            output='screen',
            parameters=[LaunchConfiguration('params_file'),
                        {'use_sim_time': LaunchConfiguration('use_sim_time')}],
        ),
    ])
