# Parameters of fmvnet_node (fmvnet_ros/node.py) and fmvnet_lifecycle_node, every one with its default.
# Use:  fmvnet_node --ros-args --params-file config/fmvnet_node.yaml -p model_path:=/path/model.onnx
# or the launch files fmvnet_ros/launch/fmvnet.launch.{xml,py}. They are read at start-up (at
# configure for fmvnet_lifecycle_node); an invalid value stops the node there (fails configure)
# with a message naming it. The ones marked "Live" can also be set while the node runs
# (ros2 param set /fmvnet_node NAME VALUE): checked the same way, refused with the reason if
# invalid, taken from the next scan. All others are read-only; `ros2 param describe` says why.
# Written from fmvnet_core/runtime/parameters.py by `python -m fmvnet_core.runtime.parameter_file --write`:
# change the parameter there and write this file anew rather than editing it.
fmvnet_node:
  ros__parameters:

    # ONNX model written by `fmvnet export` (its metadata gives classes, colours and the range-image
    # pipeline). A relative path is looked up in the working directory, then in the source tree,
    # then in share/fmvnet_ros/ of the install. auto = the shipped CPU family (config/models.yaml):
    # at start-up each is timed through the whole per-scan path and the most accurate whose scan
    # time leaves 15 % of the sensor's period free is kept (logged, and in /diagnostics); a named
    # file is kept as it is.
    model_path: "auto"
    # Scans per second the node must keep up with, for model_path auto; 0 = the sensor's
    # (sensor_profile's scan period; empty: the model's training sensor, 10 Hz for HDL-64E).
    # Range: 0 .. 1000.
    scan_rate_hz: 0.0
    # ONNX Runtime execution providers in order of preference, full or short names (tensorrt, cuda,
    # openvino, cpu), CPU always last; [auto] with precision auto times every provider and precision
    # that runs the model here on the warm-up input and keeps the fastest; named providers keep the
    # first that runs it. An unknown name stops the node.
    providers: ["auto"]
    # Inference precision of an fp32 model: fp32, bf16 (OpenVINO on CPUs with bf16), fp16 (TensorRT;
    # OpenVINO emulates it on CPUs); auto considers fp32 and each faster precision whose labels
    # agreed with fp32 on >= 99 % of real-scan pixels at export, and keeps the fastest on the
    # warm-up input. One of: auto, fp32, bf16, fp16.
    precision: "auto"
    # Inference threads (ONNX Runtime intra-op, OpenVINO's); 0 = the runtime's default.
    # Range: 0 .. 256.
    threads: 0
    # Sensor name in config/sensors.yaml; empty = the sensor the model was trained for. Sensors:
    # hdl64e, hdl32e, vlp16, vlp32c, pandora40, os0-32, os0-64, os0-128, os1-32, os1-64, os1-128,
    # os2-32, os2-64, os2-128, pandar-xt32, pandar-qt64, os128.
    sensor_profile: ""
    # Lasers of the sensor (16, 32, 64, 128 ...); 0 = those of sensor_profile (empty: of the model's
    # training sensor). With scan unfolding (SU++) it must equal the model's height.
    # Range: 0 .. 1024.
    num_rings: 0
    # Upper vertical field of view, used only by spherical projection; fov_up_deg = fov_down_deg = 0
    # takes it from sensor_profile (empty: the model's training sensor). Range: -90 .. 90.
    fov_up_deg: 0.0
    # Lower vertical field of view (see fov_up_deg). Range: -90 .. 90.
    fov_down_deg: 0.0
    # How ring values map to range-image rows (top beam in row 0): auto learns each ring's elevation
    # from the first scans (top-first, bottom-first and laser-id numbering alike) and re-checks it;
    # top_first / bottom_first pin the numbering; by_elevation learns it on every scan. One of:
    # auto, top_first, bottom_first, by_elevation.
    ring_order: "auto"
    # Name of the per-point laser index field (Velodyne/Ouster: ring, Hesai/nebula: channel, others:
    # laser_id). Must differ from intensity_field and from x, y, z.
    ring_field: "ring"
    # Name of the intensity field (kitti2bag: i, Ouster: intensity or reflectivity).
    intensity_field: "intensity"
    # Multiplies the intensity field before the model. The model expects the range of its training
    # data (SemanticKITTI remission: 0-1), so a 0-255 driver needs 0.00392156862745098. Never
    # guessed: the value used is logged at start-up. Range: 0 .. 1e+06.
    # Live: takes effect from the next scan.
    intensity_scale: 1.0
    # What to do with an unorganised cloud that has no ring field: rig = Ring Indices Generation
    # (Alg. 1, clouds in sensor order such as KITTI), sp = spherical projection, reject = skip the
    # scan. Organised clouds use their row as ring. One of: rig, sp, reject.
    missing_ring: "rig"
    # Scans with fewer points (width x height, missing returns included) are skipped.
    # Range: 1 .. 1e+08.
    # Live: takes effect from the next scan.
    min_points: 100
    # Scans with more points are skipped; 0 = 2 x rings x max_ring_points of the sensor profile.
    # Range: 0 .. 1e+08.
    # Live: takes effect from the next scan.
    max_points: 0
    # Class names (model metadata) removed from ~/output/filtered; points without a label (missing
    # returns) have class 0, 'unlabeled' in SemanticKITTI.
    # Live: takes effect from the next scan.
    filtered_classes: ["unlabeled"]
    # [x_min, y_min, z_min, x_max, y_max, z_max] in the cloud's frame: points inside are also
    # removed from ~/output/filtered (the robot's own body); all zeros = no box.
    # Live: takes effect from the next scan.
    filtered_crop_box: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    skew:
      # nav_msgs/Odometry topic whose twist skews deskewed (motion-compensated) input back before
      # projection (Sec. IV-B); empty = off.
      odometry_topic: ""
      # Per-point time field used for skewing; when the cloud lacks it, time comes from the azimuth
      # and the sensor's scan period.
      time_field: "time"
      # Multiplies the time field to give seconds (Ouster t in ns: 1e-9). Range: 0 .. 1e+06.
      time_scale: 1.0

    qos:
      input:
        # Input QoS reliability: best_effort (sensor-data QoS, what drivers publish) or reliable.
        # One of: best_effort, reliable.
        reliability: "best_effort"
        # Input QoS history depth. Range: 1 .. 100.
        depth: 1

      output:
        # QoS reliability of every output topic: reliable or best_effort. One of: best_effort,
        # reliable.
        reliability: "reliable"
        # QoS history depth of every output topic. Range: 1 .. 100.
        depth: 1

    diagnostics:
      # Processing-time budget per scan; /diagnostics warns above it and errors above twice it.
      # Range: 0.1 .. 100000.
      # Live: takes effect from the next /diagnostics report.
      max_processing_ms: 100.0
      # /diagnostics warns when more than this fraction of the scans of a period (received or lost
      # in transit) were dropped (a newer scan arrived first), malformed or lost in transit.
      # Range: 0 .. 1.
      # Live: takes effect from the next /diagnostics report.
      max_drop_ratio: 0.2
      # Period of /diagnostics messages. Range: 0.1 .. 60.
      period_s: 1.0

    debug:
      # Publish ~/debug/processing_time/<stage>_ms and ~/debug/pipeline_latency_ms.
      publish_timings: true

    # An override of a parameter the node does not have (a typo such as knni_window) stops the node
    # instead of only being warned about.
    strict_parameters: false
