# The VGN / GIGA clutter-removal scene (ethz-asl/vgn, src/vgn/experiments/clutter_removal.py;
# GIGA's scripts/sim_grasp_multiple.py), on the UR10-class arm with the Robotiq 2F-85: a
# 30 cm workspace cube on the table, its corner at (0.45, -0.15, 0) so that its centre
# (0.6, 0) lies 0.6 m in front of the arm base, where the arm reaches it from above and
# from the sides; one fixed side camera, 640 x 480 (VGN's fx = fy = 540 px), its optical
# centre on the sphere of radius 0.6 m about the cube's centre (0.6, 0, 0.15), 60 deg from
# vertical, on the -y side (GIGA's side view, phi = -90 deg), looking at the centre.
# The objects are the pool a round draws from (egrasp_drake/apps/vgn_clutter.py places
# them; the poses here are only the build's defaults, off the workspace): the project's
# models the 2F-85 (85 mm stroke) holds somewhere -- the gamepad (96 mm wide), the phone,
# the scissors and the pen (flat or thin: VGN's sets have none) are left out.
plant_config:
  time_step: 0.005
  discrete_contact_approximation: sap      # TAMSI/lagged ignore the PD actuators
  contact_model: hydroelastic_with_fallback
  sap_near_rigid_threshold: 0.1           # contact compliance from the models, not the solver (docs/simulation.md)
arm:
  name: arm
  model: ur10_class
  base_pose: {translation: [0, 0, 0]}
  # observation (start) pose: the hand up and to the +y side, out of the camera's view
  initial_positions: [0.0, -1.2, 1.6, -1.97, -1.5708, 0.0]
gripper:
  name: gripper
  model: robotiq_2f85
  grip_force: 60
cameras:
  - mode: fixed
    model: d455
    # X_W(mount): the optical frame at (0.6, -0.5196, 0.45) turned -120 deg about x (z towards
    # the cube's centre, image x along +x_W); the mount 4.75 cm behind/beside it (models/d455)
    pose:
      translation: [0.6475, -0.5407, 0.4622]
      rotation: !Rpy {deg: [-120, 0, 0]}
    config:
      name: camera
      width: 640
      height: 480
      focal: !FocalLength {x: 540, y: 540}
      z_near: 0.1
      z_far: 2.0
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
    pose: {translation: [0.7, 0, 0]}
objects:
  - {name: apple, model: apple, pose: {translation: [1.2, -0.5, 0.1]}}
  - {name: banana, model: banana, pose: {translation: [1.2, -0.4, 0.1]}}
  - {name: bottle, model: bottle, pose: {translation: [1.2, -0.3, 0.2]}}
  - {name: box, model: box, pose: {translation: [1.2, -0.2, 0.1]}}
  - {name: can, model: can, pose: {translation: [1.2, -0.1, 0.1]}}
  - {name: cup, model: cup, pose: {translation: [1.2, 0.0, 0.1]}}
  - {name: glasses_case, model: glasses_case, pose: {translation: [1.2, 0.1, 0.1]}}
  - {name: glue, model: glue, pose: {translation: [1.2, 0.2, 0.1]}}
  - {name: mouse, model: mouse, pose: {translation: [1.2, 0.3, 0.1]}}
  - {name: tape, model: tape, pose: {translation: [1.2, 0.4, 0.1]}}
random_seed: 0
