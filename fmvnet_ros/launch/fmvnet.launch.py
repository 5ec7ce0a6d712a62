"""fmvnet_node with the shipped parameter file (the Python twin of fmvnet.launch.xml).

ros2 launch fmvnet_ros fmvnet.launch.py input_topic:=/velodyne_points model_path:=/path/model.onnx
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = (
    ("input_topic", "/points_raw", "sensor_msgs/PointCloud2 topic of the LiDAR driver"),
    ("model_path", "models/fast_fmvnet_semantickitti.onnx", "ONNX model exported by `fmvnet export`"),
    ("params_file", PathJoinSubstitution([FindPackageShare("fmvnet_ros"), "config", "fmvnet_node.yaml"]),
     "parameter file"),
    ("intensity_scale", "1.0", "multiplies the intensity field (1/255 for 0-255 drivers)"),
    ("use_sim_time", "false", "true when replaying a bag with --clock"),
)


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument(name, default_value=default, description=text)
                 for name, default, text in ARGUMENTS]
    node = Node(
        package="fmvnet_ros",
        executable="fmvnet_node",
        name="fmvnet_node",
        output="screen",
        parameters=[
            LaunchConfiguration("params_file"),
            {
                "model_path": LaunchConfiguration("model_path"),
                "intensity_scale": ParameterValue(LaunchConfiguration("intensity_scale"), value_type=float),
                "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool),
            },
        ],
        remappings=[("~/input/points", LaunchConfiguration("input_topic"))],
    )
    return LaunchDescription([*arguments, node])
