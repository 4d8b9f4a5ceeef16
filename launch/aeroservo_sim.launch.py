"""Start the aeroservo_sim node graph in a ROS 2 install.

    ros2 launch aeroservo_sim aeroservo_sim.launch.py
    ros2 launch aeroservo_sim aeroservo_sim.launch.py mode:=realtime speed:=6.453 \
        controller:=/path/to/gain.yaml params:=/path/to/params.yaml
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    share = get_package_share_directory('aeroservo_sim')
    default_params = os.path.join(share, 'config', 'aeroservo_sim.yaml')
    params = LaunchConfiguration('params')
    mode = LaunchConfiguration('mode')
    speed = LaunchConfiguration('speed')
    controller = LaunchConfiguration('controller')
    duration = LaunchConfiguration('duration')
    use_sim_time = LaunchConfiguration('use_sim_time')
    # a string parameter even when empty or a bare number such as '1'
    cpus = ParameterValue(LaunchConfiguration('cpus'), value_type=str)
    return LaunchDescription([
        DeclareLaunchArgument('params', default_value=default_params,
                              description='ros__parameters YAML for the three nodes'),
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='realtime | lockstep | freerun'),
        DeclareLaunchArgument('speed', default_value='17.447', description='airspeed [m/s]'),
        DeclareLaunchArgument('controller', default_value='zero',
                              description="'zero', a controller YAML file or 'module:Class'"),
        DeclareLaunchArgument('duration', default_value='0.0',
                              description='sim seconds before the plant stops (0: never)'),
        # the disturbance node follows the plant's /clock, which a realtime plant does not
        # publish: then it runs on the wall clock
        DeclareLaunchArgument('use_sim_time', default_value=PythonExpression(
            ["'false' if '", mode, "' == 'realtime' else 'true'"]),
            description='disturbance node on the plant /clock (default: unless realtime)'),
        DeclareLaunchArgument('cpus', default_value='',
                              description="CPU list for plant and controller, e.g. '1' "
                                          "(lockstep: both on one CPU is fastest)"),
        Node(package='aeroservo_sim', executable='plant_node', name='plant_node',
             output='screen',
             parameters=[params, {'mode': mode, 'speed': speed, 'duration': duration,
                                 'cpus': cpus}]),
        Node(package='aeroservo_sim', executable='controller_node', name='controller_node',
             output='screen',
             # the controller keeps its own time (k dt): no /clock on the loop's critical path
             parameters=[params, {'mode': mode, 'controller': controller, 'cpus': cpus}]),
        Node(package='aeroservo_sim', executable='disturbance_node', name='disturbance_node',
             output='screen',
             parameters=[params, {'speed': speed, 'use_sim_time': use_sim_time}]),
    ])
