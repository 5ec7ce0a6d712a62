<?xml version="1.0"?>
<!-- fmvnet_node with the shipped parameter file.
     ros2 launch fmvnet_ros fmvnet.launch.xml input_topic:=/velodyne_points model_path:=/path/model.onnx -->
<launch>
  <arg name="input_topic" default="/points_raw" description="sensor_msgs/PointCloud2 topic of the LiDAR driver"/>
  <arg name="model_path" default="models/fast_fmvnet_semantickitti.onnx" description="ONNX model exported by `fmvnet export`"/>
  <arg name="params_file" default="$(find-pkg-share fmvnet_ros)/config/fmvnet_node.yaml" description="parameter file"/>
  <arg name="intensity_scale" default="1.0" description="multiplies the intensity field (1/255 for 0-255 drivers)"/>
  <arg name="use_sim_time" default="false" description="true when replaying a bag with --clock"/>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var model_path)"/>
    <param name="intensity_scale" value="$(var intensity_scale)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
</launch>
