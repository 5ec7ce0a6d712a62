"""fmvnet_node with the shipped parameter file (the Python twin of fmvnet.launch.xml).

ros2 launch fmvnet_ros fmvnet.launch.py input_topic:=/velodyne_points model_path:=/path/model.onnx
ros2 launch fmvnet_ros fmvnet.launch.py managed:=true              # configured and activated by launch
ros2 launch fmvnet_ros fmvnet.launch.py managed:=true autostart:=false   # for a lifecycle manager
ros2 launch fmvnet_ros fmvnet.launch.py rviz:=true fixed_frame:=os_sensor  # and RViz2 showing the labels

``model_path`` and ``intensity_scale`` reach the node only when given, so that otherwise the
values in ``params_file`` hold. ``managed:=true`` starts ``fmvnet_lifecycle_node`` (same name,
topics and parameters) as a launch ``LifecycleNode``; with ``autostart`` (the default) launch
asks it to configure, and to activate once configure has succeeded; without, it stays
unconfigured until a lifecycle manager (nav2_lifecycle_manager, ``ros2 lifecycle set``) moves it.
``rviz:=true`` starts ``rviz2`` with ``rviz_config`` (the shipped ``config/fmvnet.rviz``: the
labelled cloud in its class colours and the label image) in ``fixed_frame``, the clouds' frame.
Written with launch_ros's ChangeState events, which Jazzy has (its LifecycleNode has no
``autostart`` argument).
"""

from launch import Action, LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare
from lifecycle_msgs.msg import Transition

ARGUMENTS = (
    ("input_topic", "/points_raw", "sensor_msgs/PointCloud2 topic of the LiDAR driver"),
    ("model_path", "", "ONNX model exported by `fmvnet export` (default: the parameter file's)"),
    ("params_file", PathJoinSubstitution([FindPackageShare("fmvnet_ros"), "config", "fmvnet_node.yaml"]),
     "parameter file"),
    ("intensity_scale", "", "multiplies the intensity field, 1/255 for 0-255 drivers (default: the parameter file's)"),
    ("use_sim_time", "false", "true when replaying a bag with --clock"),
    ("managed", "false", "true: fmvnet_lifecycle_node, a managed (lifecycle) node"),
    ("autostart", "true", "with managed: launch configures and activates it; false: a lifecycle manager does"),
    ("rviz", "false", "true: also start rviz2 with rviz_config"),
    ("rviz_config", PathJoinSubstitution([FindPackageShare("fmvnet_ros"), "config", "fmvnet.rviz"]),
     "RViz2 config (default: the labelled cloud and the label image of the node)"),
    ("fixed_frame", "velodyne", "RViz2's fixed frame: the frame_id of the input clouds"),
)
#: Arguments passed as node parameters only when not empty, with their parameter types.
OPTIONAL_PARAMETERS = {"model_path": str, "intensity_scale": float}


def _true(context: LaunchContext, name: str) -> bool:
    return LaunchConfiguration(name).perform(context).strip().lower() in ("true", "1", "yes")


def _change_state(node: LifecycleNode, transition_id: int) -> EmitEvent:
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node), transition_id=transition_id))


def _rviz(context: LaunchContext) -> list[Action]:
    if not _true(context, "rviz"):
        return []
    return [Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
                 arguments=["-d", LaunchConfiguration("rviz_config"), "-f", LaunchConfiguration("fixed_frame")],
                 parameters=[{"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}])]


def _node(context: LaunchContext) -> list[Action]:
    overrides = {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
    for name, value_type in OPTIONAL_PARAMETERS.items():
        if LaunchConfiguration(name).perform(context):
            overrides[name] = ParameterValue(LaunchConfiguration(name), value_type=value_type)
    parameters = [LaunchConfiguration("params_file"), overrides]
    remappings = [("~/input/points", LaunchConfiguration("input_topic"))]
    if not _true(context, "managed"):
        return [Node(package="fmvnet_ros", executable="fmvnet_node", name="fmvnet_node", output="screen",
                     parameters=parameters, remappings=remappings)]
    node = LifecycleNode(package="fmvnet_ros", executable="fmvnet_lifecycle_node", name="fmvnet_node", namespace="",
                         output="screen", parameters=parameters, remappings=remappings)
    if not _true(context, "autostart"):
        return [node]
    # Activate after a successful configure only (not again after a deactivate: start_state).
    activate = RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=node, start_state="configuring", goal_state="inactive",
        entities=[_change_state(node, Transition.TRANSITION_ACTIVATE)]))
    return [activate, node, _change_state(node, Transition.TRANSITION_CONFIGURE)]


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument(name, default_value=default, description=text)
                 for name, default, text in ARGUMENTS]
    return LaunchDescription([*arguments, OpaqueFunction(function=_node), OpaqueFunction(function=_rviz)])
