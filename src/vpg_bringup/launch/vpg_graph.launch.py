"""launch_ros entry for robot PCs with a full ROS 2 Jazzy install:

    ros2 launch vpg_bringup vpg_graph.launch.py graph:=real config_dir:=/path/to/vpg-ros/config

It starts the same nodes, parameter files and Fast DDS profile as ``vpg launch`` (which needs no
launch_ros), reading the graph from ``config/graphs/<graph>.yaml``.
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from vpg_bringup.graph.graph_file import load_graph, resolve_graph_path


def nodes_of_graph(context):
    config_dir = LaunchConfiguration("config_dir").perform(context)
    graph = load_graph(resolve_graph_path(LaunchConfiguration("graph").perform(context),
                                          __import__("pathlib").Path(config_dir)))
    actions = [SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", os.path.join(config_dir, "fastdds_shm.xml"))]
    actions += [SetEnvironmentVariable(name, value) for name, value in graph.env.items()]
    for spec in graph.nodes:
        actions.append(Node(package=spec.package, executable=spec.executable, name=spec.name,
                            parameters=[str(p) for p in spec.params], arguments=list(spec.args),
                            output="screen", respawn=spec.restart))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("graph", default_value="sim", description="graph under config/graphs"),
        DeclareLaunchArgument("config_dir", default_value=os.environ.get("VPG_CONFIG_DIR", "config"),
                              description="the repository's config/ folder"),
        OpaqueFunction(function=nodes_of_graph),
    ])
