<?xml version="1.0"?>
<!-- fmvnet_node with the shipped parameter file.
     ros2 launch fmvnet_ros fmvnet.launch.xml input_topic:=/velodyne_points model_path:=/path/model.onnx
     model_path and intensity_scale reach the node only when given, so that otherwise the values
     in params_file hold. A <param> cannot be conditional, so there is one <node> per case. -->
<launch>
  <arg name="input_topic" default="/points_raw" description="sensor_msgs/PointCloud2 topic of the LiDAR driver"/>
  <arg name="model_path" default="" description="ONNX model exported by `fmvnet export` (default: the parameter file's)"/>
  <arg name="params_file" default="$(find-pkg-share fmvnet_ros)/config/fmvnet_node.yaml" description="parameter file"/>
  <arg name="intensity_scale" default="" description="multiplies the intensity field, 1/255 for 0-255 drivers (default: the parameter file's)"/>
  <arg name="use_sim_time" default="false" description="true when replaying a bag with --clock"/>
  <let name="model_given" value="$(eval &quot;'$(var model_path)' != ''&quot;)"/>
  <let name="scale_given" value="$(eval &quot;'$(var intensity_scale)' != ''&quot;)"/>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen"
        if="$(eval &quot;not $(var model_given) and not $(var scale_given)&quot;)">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen"
        if="$(eval &quot;$(var model_given) and not $(var scale_given)&quot;)">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var model_path)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen"
        if="$(eval &quot;not $(var model_given) and $(var scale_given)&quot;)">
    <param from="$(var params_file)"/>
    <param name="intensity_scale" value="$(var intensity_scale)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
  <node pkg="fmvnet_ros" exec="fmvnet_node" name="fmvnet_node" output="screen"
        if="$(eval &quot;$(var model_given) and $(var scale_given)&quot;)">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var model_path)"/>
    <param name="intensity_scale" value="$(var intensity_scale)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <remap from="~/input/points" to="$(var input_topic)"/>
  </node>
</launch>
