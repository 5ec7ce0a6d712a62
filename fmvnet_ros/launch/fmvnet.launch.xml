<?xml version="1.0"?>
<!-- fmvnet_node with a parameter file (default: the shipped one).
     ros2 launch fmvnet_ros fmvnet.launch.xml input_topic:=/velodyne_points params_file:=/path/my_fmvnet.yaml
     model_path, intensity_scale and every other parameter come from params_file: a <param> cannot be
     left out conditionally, and passing one here would override the file. fmvnet.launch.py also
     takes model_path and intensity_scale as launch arguments. -->
<launch>
  <arg name="input_topic" default="/points_raw" description="sensor_msgs/PointCloud2 topic of the LiDAR driver"/>
  <arg name="params_file" default="$(find-pkg-share fmvnet_ros)/config/fmvnet_node.yaml" description="parameter file"/>
  <arg name="use_sim_time" default="false" description="true when replaying a bag with --clock"/>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
</launch>
