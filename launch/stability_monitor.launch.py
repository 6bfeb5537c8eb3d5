"""Launch the stability monitor with a parameter file (real ROS 2 installs).

    ros2 launch stability_monitor stability_monitor.launch.py \
        params_file:=/path/to/params.yaml use_sim_time:=false \
        robot_state_publisher:=true urdf:=/path/to/robot.urdf rviz:=true namespace:=robot1

Defaults to the package's own humanoid (config/sm_humanoid.yaml, urdf/sm_humanoid.urdf).
With ``robot_state_publisher:=true`` the URDF is also published on robot_description
(the monitor can then leave ``robot_description_file`` empty) and /tf from joint_states;
``rviz:=true`` opens RViz with the package's view of the monitor's outputs. Everything
runs in ``namespace`` (one per robot).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import Command, LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'stability_monitor'
EXECUTABLE = 'stability_monitor_node'


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'config', 'sm_humanoid.yaml'),
            description='ROS 2 parameter file with a stability_monitor section'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (bag replay, simulation)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes and their relative topics'),
        DeclareLaunchArgument('robot_state_publisher', default_value='false',
                              description='also run robot_state_publisher on the URDF'),
        DeclareLaunchArgument('urdf', default_value=os.path.join(share, 'urdf',
                                                                 'sm_humanoid.urdf'),
                              description='URDF for robot_state_publisher'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description="open RViz with the package's view"),
        Node(
            package=PACKAGE,
            executable=EXECUTABLE,
            name='stability_monitor',
            namespace=namespace,
            output='screen',
            parameters=[LaunchConfiguration('params_file'), {'use_sim_time': use_sim_time}],
        ),
        Node(
            package='robot_state_publisher',
            executable='robot_state_publisher',
            namespace=namespace,
            output='screen',
            condition=IfCondition(LaunchConfiguration('robot_state_publisher')),
            parameters=[{'robot_description': ParameterValue(
                Command(['cat ', LaunchConfiguration('urdf')]), value_type=str),
                'use_sim_time': use_sim_time}],
        ),
        Node(
            package='rviz2',
            executable='rviz2',
            namespace=namespace,
            output='screen',
            condition=IfCondition(LaunchConfiguration('rviz')),
            arguments=['-d', os.path.join(share, 'viewing', 'stability_monitor.rviz')],
            parameters=[{'use_sim_time': use_sim_time}],
        ),
    ])
