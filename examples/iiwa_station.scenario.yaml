# Drake's iiwa 14 with a Schunk WSG 50, a table and a brick, for manipulation's MakeHardwareStation.
# Used by examples/iiwa_station.py, `multipoint-ctrl iiwa --simulated` and tests/drake/test_station.py.
# The drake_models files are bundled with multipoint_ctrl (use_bundled_drake_models); the table and
# the brick come with Drake's wheel (package://drake/...).
directives:
- add_model:
    name: iiwa
    file: package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf
    default_joint_positions:   # = robots.ARMS["iiwa14"].q_home [rad]
      iiwa_joint_1: [0.0]
      iiwa_joint_2: [0.6]
      iiwa_joint_3: [0.0]
      iiwa_joint_4: [-1.6]
      iiwa_joint_5: [0.0]
      iiwa_joint_6: [0.9]
      iiwa_joint_7: [0.0]
- add_weld:
    parent: world
    child: iiwa::base
- add_model:
    name: wsg
    file: package://drake_models/wsg_50_description/sdf/schunk_wsg_50_with_tip.sdf
- add_weld:
    parent: iiwa::iiwa_link_7
    child: wsg::body
    X_PC:
      translation: [0, 0, 0.09]
      rotation: !Rpy { deg: [90, 0, 90] }
- add_model:
    name: table
    file: package://drake/examples/kuka_iiwa_arm/models/table/extra_heavy_duty_table_surface_only_collision.sdf
- add_weld:
    parent: world
    child: table::link
    X_PC:
      translation: [0.75, 0, -0.7645]   # the top at z = 0
- add_model:
    name: brick
    file: package://drake/examples/kuka_iiwa_arm/models/objects/simple_cuboid.urdf
    default_free_body_pose:
      base_link:
        translation: [0.75, 0.25, 0.03]
model_drivers:
  iiwa: !IiwaDriver
    control_mode: torque_only     # or position_and_torque
    hand_model_name: wsg
  wsg: !SchunkWsgDriver {}
