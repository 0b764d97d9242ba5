# vgn_pile.yaml with the papers' free-floating hand instead of the arm (vgn.hand:
# floating; egrasp_drake/apps/vgn_clutter.py hand_scenario): the Robotiq 2F-85's mount on six
# PD-controlled joints (x, y, z, yaw, pitch, roll; models/arms/floating_hand.sdf, no links that
# touch anything) standing over the workspace's centre, its start 0.8 m above it, out of the
# camera's view.  The same protocol, rounds (seed, placements) and noise draws as
# vgn_pile.yaml; its cells are named floating/ws/0mm (the arm's: arm/ws/0mm).  What
# the free hand changes: no arm link can touch the scene or stand in the view, the validator's
# IK reaches every pose in the workspace (only the gripper's own collisions and the pregrasp
# check remain), the moves through free space are kinematic as before (physics: fast, as the
# papers' teleported hand).
# Published (their objects, free hand; not comparable): VGN 60.7 / 44.0 %, GIGA 69.8 / 51.1 %, EdgeGraspNet ~92 % GSR, GPD 17.7 % GSR.
#   egrasp bench --grid vgn_pile_floating --methods adaptive --trials 50 --workers 1 --db vgn.sqlite
#   egrasp report vgn.sqlite --out report/vgn/
name: vgn_pile_floating
scenario: ../vgn_clutter.yaml
trials: 100                      # rounds (the papers: 100 rounds x 5 seeds)
methods: [adaptive, paper, antipodal, pointnet]
distances:                       # (unused by the placement: the workspace cube's distances)
  - {name: ws, min: 0.4, max: 0.9}
noise_mm: [0]                    # no per-point Gaussian: the protocol's depth noise instead
success_height: 0.04
lift_height: 0.10                # the retreat
hold_time: 0.5
observe: fixed
physics: fast
seed: 1
vgn:
  mode: pile
  hand: floating
  objects_per_round: 5
  workspace_origin: [0.45, -0.15, 0.0]
  workspace_size: 0.30
  packed_xy: [0.08, 0.22]
  packed_tries: 12
  pile_xy: [0.10, 0.20]
  drop_height: 0.20
  max_failures: 2
  pregrasp_distance: 0.05
  depth_noise: dexnet
