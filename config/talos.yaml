# stability_monitor parameters for PAL Robotics' Talos (URDF from example-robot-data).
#   pip install example-robot-data
#   export TALOS_URDF=$(python -c "import cmeel, pathlib; print(pathlib.Path(cmeel.__file__).parent.parent / 'cmeel.prefix/share/example-robot-data/robots/talos_data/robots/talos_full_v2.urdf')")
# The sole polygon is the Talos foot plate (0.21 x 0.13 m) around left/right_sole_link; the
# wrenches are those of the ankle force/torque sensors, expressed in leg_*_6_link.
stability_monitor:
  ros__parameters:
    robot_description_file: ${TALOS_URDF}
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
      sole_vertices: [0.105, 0.065, -0.105, 0.065, -0.105, -0.065, 0.105, -0.065]
      contact_force_threshold: 50.0
      support: true
    right_foot:
      frame: right_sole_link
      wrench_topic: right_foot/wrench
      sole_vertices: [0.105, 0.065, -0.105, 0.065, -0.105, -0.065, 0.105, -0.065]
      contact_force_threshold: 50.0
      support: true
    wrench_timeout: 0.02
    odometry_timeout: 0.05
