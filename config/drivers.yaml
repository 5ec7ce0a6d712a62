# ROS 2 LiDAR drivers: how each one lays out the sensor_msgs/PointCloud2 it publishes.
# Read from the drivers' own sources (paths below); config/sensors.yaml names, per sensor, the
# drivers that publish it. fmvnet_core.simulation.driver_clouds builds clouds in these layouts.
# package         – the ROS 2 package (and the setting that selects this layout)
# layout          – the point layout (fields, types, offsets, point_step) in driver_clouds
# ring_field      – the field holding the laser's ring
# ring_numbering  – top_first: 0 = highest beam; bottom_first: 0 = lowest beam;
#                   laser_id: the sensor's laser id (the order of laser_elevations_deg)
# intensity_dtype / intensity_max – the intensity field's type and its full-scale value
# organized       – publishes rings x columns (false: one row, height 1)
# missing_returns – nan: kept with NaN x, y, z (organised); dropped: not published;
#                   zeros: published at x = y = z = 0

ouster_ros:
  # ouster-lidar/ouster-ros (jazzy-devel): ouster-ros/include/ouster_ros/os_point.h (Point),
  # ouster-ros/src/point_cloud_compose.h (scan_to_cloud_f: ring = row u from the top, t in ns
  # from the scan's first column, NaN xyz for returns outside min/max range, organised rows);
  # intensity is the signal, a float of the sensor's 16-bit value.
  package: ouster_ros (point_type:=original, organized:=true)
  layout: ouster_original
  ring_field: ring
  ring_numbering: top_first
  intensity_dtype: float32
  intensity_max: 65535.0
  organized: true
  missing_returns: nan
velodyne_pointcloud:
  # ros-drivers/velodyne (ros2): velodyne_pointcloud/src/lib/pointcloudXYZIRT.cpp and
  # organized_cloudXYZIRT.cpp (fields packed by addPointField, point_step 22; organize_cloud
  # gives one row per firing, the ring as the column, NaN for returns out of range);
  # src/lib/calibration.cpp numbers laser_ring by increasing elevation; rawdata.cpp stores the
  # raw 8-bit intensity as float and time in s from the scan's first packet.
  package: velodyne_pointcloud (velodyne_transform_node; organize_cloud:=false)
  layout: velodyne_xyzirt
  ring_field: ring
  ring_numbering: bottom_first
  intensity_dtype: float32
  intensity_max: 255.0
  organized: false
  missing_returns: dropped
nebula_velodyne:
  # tier4/nebula: src/nebula_core/nebula_core_common/include/nebula_core_common/point_types.hpp
  # (PointXYZIRCAEDT), src/nebula_velodyne/nebula_velodyne_decoders/src/decoders/vlp32_decoder.cpp
  # (channel = corrections.laser_ring, numbered by increasing elevation in
  # nebula_velodyne_common/src/velodyne_calibration_decoder.cpp; nebula's VLP-16 reference
  # cloud in ../shared/data has channel 1 at -13 deg ... 15 at +15 deg; vlp16_decoder.cpp fills
  # azimuth clockwise from +x and elevation with its sine), time_stamp in ns from the cloud's
  # stamp.
  package: nebula_velodyne (Autoware)
  layout: nebula_velodyne_xyzircaedt
  ring_field: channel
  ring_numbering: bottom_first
  intensity_dtype: uint8
  intensity_max: 255.0
  organized: false
  missing_returns: dropped
nebula_hesai:
  # tier4/nebula: point_types.hpp as above; src/nebula_hesai/nebula_hesai_decoders/include/
  # nebula_hesai_decoders/decoders/hesai_decoder.hpp sets channel = channel_id, the row of the
  # calibration CSV.
  package: nebula_hesai (Autoware)
  layout: nebula_xyzircaedt
  ring_field: channel
  ring_numbering: laser_id
  intensity_dtype: uint8
  intensity_max: 255.0
  organized: false
  missing_returns: dropped
hesai_ros_driver:
  # HesaiTechnology/HesaiLidar_ROS_2.0: src/manager/source_driver_ros2.hpp (ToRosMsg: fields
  # packed by addPointField, point_step 26, height 1); HesaiLidar_SDK_2.0
  # libhesai/UdpParser/src/udp6_1_parser.cc (XT) and udp3_1_parser.cc (QT): ring = channel
  # index, every channel of every block published (no return: x = y = z = 0), intensity the
  # 8-bit reflectivity, timestamp the block's absolute time in s.
  package: hesai_ros_driver (HesaiLidar_ROS_2.0)
  layout: hesai_xyzirt
  ring_field: ring
  ring_numbering: laser_id
  intensity_dtype: float32
  intensity_max: 255.0
  organized: false
  missing_returns: zeros
