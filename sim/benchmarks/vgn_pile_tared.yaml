# vgn_pile.yaml with the depth tared on the table: the same protocol, rounds (seed, placements)
# and noise draws, but every method's perception measures the depth image's scale on the
# table's top, whose pose the robot knows, and divides it out before the clouds are made
# (vgn.depth_tare; egrasp_drake/estimation/depth_tare.py: the protocol's Gamma draw is a 3.2 %
# scale error, 1.9 cm along the rays at 0.6 m).  The protocol hands the planner the noisy image;
# what the planner does with it is its own, and VGN's own planner knows the table's pose too
# (its TSDF is built in the table's frame).  Say which grid a number comes from.
#   egrasp bench --grid vgn_pile_tared --methods adaptive --trials 50 --workers 1 --db vgn.sqlite
name: vgn_pile_tared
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
  hand: arm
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
  depth_tare: true
