<?xml version="1.0"?>
<!-- fmvnet_node with a parameter file (default: the shipped one).
     ros2 launch fmvnet_ros fmvnet.launch.xml input_topic:=/velodyne_points params_file:=/path/my_fmvnet.yaml
     model_path, intensity_scale and every other parameter come from params_file: a <param> cannot be
     left out conditionally, and passing one here would override the file. fmvnet.launch.py also
     takes model_path and intensity_scale as launch arguments.
     managed:=true starts fmvnet_lifecycle_node instead (same name, topics and parameters), left
     unconfigured for a lifecycle manager (nav2_lifecycle_manager with node_names [fmvnet_node],
     or ros2 lifecycle set /fmvnet_node configure, then activate). Jazzy's XML front end has no
     <lifecycle_node> tag (nor autostart); fmvnet.launch.py managed:=true configures and activates it.
     rviz:=true starts rviz2 with rviz_config (the shipped config/fmvnet.rviz: the labelled cloud in
     its class colours and the label image) in fixed_frame, the clouds' frame. -->
<launch>
  <arg name="input_topic" default="/points_raw" description="sensor_msgs/PointCloud2 topic of the LiDAR driver"/>
  <arg name="params_file" default="$(find-pkg-share fmvnet_ros)/config/fmvnet_node.yaml" description="parameter file"/>
  <arg name="use_sim_time" default="false" description="true when replaying a bag with --clock"/>
  <arg name="managed" default="false" description="true: fmvnet_lifecycle_node, a managed node a lifecycle manager brings up"/>
  <arg name="rviz" default="false" description="true: also start rviz2 with rviz_config"/>
  <arg name="rviz_config" default="$(find-pkg-share fmvnet_ros)/config/fmvnet.rviz" description="RViz2 config (default: the labelled cloud and the label image of the node)"/>
  <arg name="fixed_frame" default="velodyne" description="RViz2's fixed frame: the frame_id of the input clouds"/>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen" unless="$(var managed)">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
  <node pkg="fmvnet_ros" exec="fmvnet_lifecycle_node" name="fmvnet_node" output="screen" if="$(var managed)">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
  <node pkg="rviz2" exec="rviz2" name="rviz2" output="screen" args="-d $(var rviz_config) -f $(var fixed_frame)" if="$(var rviz)">
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
