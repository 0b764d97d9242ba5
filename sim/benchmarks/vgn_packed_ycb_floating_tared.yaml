# vgn_packed_floating_tared.yaml with the YCB scans in the pool (issue 13: "the project's and the
# YCB set"): a round draws its 5 objects from the scenario's ten models (sim/vgn_clutter.yaml)
# and the six YCB objects of models/meshes/ycb/ (CC BY 4.0; models.YCB_OBJECTS: cracker box,
# sugar box, tomato soup can, mustard bottle, gelatin box, potted meat can, at their own sizes,
# which the 2F-85 holds across their narrow side: 47-73 mm).  The free-floating hand, the
# depth tared on the table, the protocol otherwise as in vgn_packed.yaml.
# Published (their objects, free hand; not comparable): VGN 74.5 / 79.2 %, GIGA 87.9 / 86.0 %, EdgeGraspNet ~92 % GSR, GPD 35.4 % GSR.
#   egrasp bench --grid vgn_packed_ycb_floating_tared --methods adaptive --trials 50 --workers 1 --db vgn.sqlite
#   egrasp report vgn.sqlite --out report/vgn/
name: vgn_packed_ycb_floating_tared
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
  depth_tare: true
  pool: [apple, banana, bottle, box, can, cup, glasses_case, glue, mouse, tape,
         ycb_cracker_box, ycb_sugar_box, ycb_soup_can, ycb_mustard_bottle, ycb_gelatin_box,
         ycb_potted_meat_can]
