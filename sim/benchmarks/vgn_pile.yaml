# Clutter removal, the VGN / GIGA protocol, pile scenes (ethz-asl/vgn,
# src/vgn/experiments/clutter_removal.py; GIGA's scripts/sim_grasp_multiple.py), on the
# UR10-class arm with the Robotiq 2F-85 (the gripper on the arm: vgn.hand = arm; the
# papers' hand floats free).  One trial is one round (egrasp_drake/apps/vgn_clutter.py):
# up to 5 objects of sim/vgn_clutter.yaml's pool in the 30 cm workspace cube, one
# observation per attempt from the fixed side camera (640 x 480, 0.6 m from the cube's
# centre, 60 deg from vertical) with the Dex-Net depth noise (systems/depth_noise.py),
# pregrasp 5 cm back along the approach (a robot contact there fails the attempt), the
# retreat 10 cm (vertical when the approach is more than 60 deg from straight down, else
# back along it; success: the target came up >= 4 cm -- 10 cm x cos 60 deg, less a
# centimetre -- and is still between the fingers), the round ended by 2 consecutive
# failures, no grasp or an empty view.  GSR = successes / attempts, DR = successes /
# objects placed, pooled over the rounds.  Published (their objects, free hand; not
# comparable): VGN 60.7 / 44.0 %, GIGA 69.8 / 51.1 %, EdgeGraspNet ~92 % GSR, GPD 17.7 % GSR.
# Where the arm makes it differ: the hand is carried by the arm, whose moves through free
# space are kinematic (physics: fast; as the papers' teleported hand) but whose links
# still take part in every contact and in the pregrasp check; the validator's IK must
# reach the pregrasp, grasp and retreat poses, which rejects grasps a free hand could
# make (those count as the planner's "no grasp" for that target); the start pose keeps
# the arm out of the view.  Our methods grasp a named target: the planner tries the
# visible objects, most visible first (the label image of the view), and executes the
# first grasp the method and the validator accept.
#   egrasp bench --grid vgn_pile --methods adaptive --trials 50 --workers 1 --db vgn.sqlite
#   egrasp report vgn.sqlite --out report/vgn/
name: vgn_pile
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
