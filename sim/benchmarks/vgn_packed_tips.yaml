# A diagnostic beside vgn_packed.yaml, NOT the protocol as the issue states it: the same rounds
# (seed, placements and noise draws), with the pregrasp 5 cm back along the approach from the
# fingertips instead of from our grasp frame G (the centre of the 2F-85's pads, 1.875 cm short of
# the tips: models.GRIPPERS["robotiq_2f85"].tip_depth - grasp_depth): a 6.875 cm pregrasp, longer
# than the protocol's (a translation moves every point of the hand alike; VGN's grasp frame sits at
# the palm).  It showed how much of the pregrasp check's failures (docs/results/vgn_clutter.md) came
# from how deep adaptive grasped (since limited: GraspEstimatorParams.pregrasp_distance).
#   egrasp bench --grid vgn_packed_tips --methods adaptive --trials 30 --workers 1 --db vgn.sqlite
name: vgn_packed_tips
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
  mode: packed
  hand: arm
  objects_per_round: 5
  workspace_origin: [0.45, -0.15, 0.0]
  workspace_size: 0.30
  packed_xy: [0.08, 0.22]
  packed_tries: 12
  pile_xy: [0.10, 0.20]
  drop_height: 0.20
  max_failures: 2
  pregrasp_distance: 0.06875       # 5 cm back from the fingertips (the pads' centre + 1.875 cm)
  depth_noise: dexnet
