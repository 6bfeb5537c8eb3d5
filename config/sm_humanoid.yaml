# Parameters of stability_monitor for the project's own humanoid (urdf/sm_humanoid.urdf).
# The same file drives the node (--ros-args --params-file) and `stability-monitor analyze`.
stability_monitor:
  ros__parameters:
    robot_description_file: ../urdf/sm_humanoid.urdf   # relative to this file
    world_frame: world
    gravity: 9.81
    ground_height: 0.0
    base:
      source: odometry
      odometry_topic: odom
      frame: base_link
    contacts: [left_foot, right_foot]
    left_foot:
      frame: left_sole_link
      wrench_topic: left_foot/wrench
      sole_vertices: [0.14, 0.06, -0.10, 0.06, -0.10, -0.06, 0.14, -0.06]
      contact_force_threshold: 30.0
      support: true
    right_foot:
      frame: right_sole_link
      wrench_topic: right_foot/wrench
      sole_vertices: [0.14, 0.06, -0.10, 0.06, -0.10, -0.06, 0.14, -0.06]
      contact_force_threshold: 30.0
      support: true
    wrench_timeout: 0.02
    odometry_timeout: 0.05
    acceleration_cutoff: 50.0
