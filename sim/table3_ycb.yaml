# sim/table3.yaml with four of its twenty objects YCB scans (issue 13: "the paper's where the
# project has them, and the YCB objects"): the third bottle, cup, mouse and apple replaced by the
# YCB mustard bottle, tomato soup can, potted meat can and sugar box (models/meshes/ycb/, CC BY
# 4.0; 0.32-0.64 dm^3, within the paper's 0.2-1.5 dm^3; the cracker box, 2.2 dm^3, and the
# gelatin box, 0.17 dm^3, are outside it).  Everything else as in sim/table3.yaml: the same
# placement region, arm, gripper, camera and objects otherwise (the grid paper_table3_ycb).
plant_config:
  time_step: 0.005
  discrete_contact_approximation: sap      # TAMSI/lagged ignore the PD actuators
  contact_model: hydroelastic_with_fallback
  sap_near_rigid_threshold: 0.1           # contact compliance from the models, not the solver (docs/simulation.md)
arm:
  name: arm
  model: ur10_class
  base_pose: {translation: [0, 0, 0]}
  # observation pose: flange at (0.62, 0, 0.62) pointing down, tilted 25 deg forward
  initial_positions: [-0.2873, -1.7599, 1.8843, -2.1156, -1.4507, 2.879]
gripper:
  name: gripper
  model: robotiq_2f85
  grip_force: 60
cameras:
  - mode: wrist
    model: d455
    # camera back face beside the gripper housing, toed in 10 deg towards the fingers
    pose:
      translation: [0, -0.065, 0]
      rotation: !Rpy {deg: [-10, 0, 0]}
    config:
      name: camera
      width: 848
      height: 480
      focal: !FovDegrees {x: 87, y: 58}
      z_near: 0.1
      z_far: 6.0
      clipping_near: 0.01
      clipping_far: 10.0
      fps: 30
      rgb: true
      depth: true
      label: true
      renderer_name: vtk
      renderer_class: !RenderEngineVtkParams {}
supports:
  - name: table
    model: table
    # table top at z = 0; the arm base 10 cm in from the near edge
    pose: {translation: [0.7, 0, 0]}
objects:
  - {name: bottle_1, model: bottle, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: cup_1, model: cup, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: gamepad_1, model: gamepad, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: mouse_1, model: mouse, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: apple_1, model: apple, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: banana_1, model: banana, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: can_1, model: can, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: bottle_2, model: bottle, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: cup_2, model: cup, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: mouse_2, model: mouse, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: apple_2, model: apple, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: banana_2, model: banana, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: gamepad_2, model: gamepad, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: can_2, model: can, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: box_1, model: box, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: ycb_mustard_bottle_1, model: ycb_mustard_bottle, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: ycb_soup_can_1, model: ycb_soup_can, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: ycb_potted_meat_can_1, model: ycb_potted_meat_can, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: ycb_sugar_box_1, model: ycb_sugar_box, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
  - {name: banana_3, model: banana, placement: {min_distance: 0.5, max_distance: 0.9, bearing_deg: [-35, 35], yaw_deg: [-180, 180], support: table, clearance: 0.01}}
random_seed: 0
