"""fmvnet_node with the shipped parameter file (the Python twin of fmvnet.launch.xml).

ros2 launch fmvnet_ros fmvnet.launch.py input_topic:=/velodyne_points model_path:=/path/model.onnx

``model_path`` and ``intensity_scale`` reach the node only when given, so that otherwise the
values in ``params_file`` hold.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = (
    ("input_topic", "/points_raw", "sensor_msgs/PointCloud2 topic of the LiDAR driver"),
    ("model_path", "", "ONNX model exported by `fmvnet export` (default: the parameter file's)"),
    ("params_file", PathJoinSubstitution([FindPackageShare("fmvnet_ros"), "config", "fmvnet_node.yaml"]),
     "parameter file"),
    ("intensity_scale", "", "multiplies the intensity field, 1/255 for 0-255 drivers (default: the parameter file's)"),
    ("use_sim_time", "false", "true when replaying a bag with --clock"),
)
#: Arguments passed as node parameters only when not empty, with their parameter types.
OPTIONAL_PARAMETERS = {"model_path": str, "intensity_scale": float}


def _node(context):
    overrides = {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
    for name, value_type in OPTIONAL_PARAMETERS.items():
        if LaunchConfiguration(name).perform(context):
            overrides[name] = ParameterValue(LaunchConfiguration(name), value_type=value_type)
    return [
        Node(
            package="fmvnet_ros",
            executable="fmvnet_node",
            name="fmvnet_node",
            output="screen",
            parameters=[LaunchConfiguration("params_file"), overrides],
            remappings=[("~/input/points", LaunchConfiguration("input_topic"))],
        )
    ]


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument(name, default_value=default, description=text)
                 for name, default, text in ARGUMENTS]
    return LaunchDescription([*arguments, OpaqueFunction(function=_node)])
