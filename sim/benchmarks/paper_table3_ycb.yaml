# paper_table3.yaml on sim/table3_ycb.yaml: the same 20-target clearing, front and back, with
# four of the targets YCB scans (the mustard bottle, the tomato soup can, the potted meat can
# and the sugar box in place of the third bottle, cup, mouse and apple).
#   egrasp bench --grid paper_table3_ycb --methods adaptive,paper,antipodal,pointnet --db table3.sqlite
#   egrasp report table3.sqlite --out report/table3/
name: paper_table3_ycb
scenario: ../table3_ycb.yaml
trials: 1                         # clearing runs per experiment (the paper: one)
methods: [adaptive, paper, antipodal, pointnet]
distances:                        # the objects' placement region, from the front base
  - {name: table, min: 0.5, max: 0.9}
noise_mm: [5]
seed: 3
clearing:
  targets: 20
  attempts: 3
  experiments:
    - {name: front}                                          # the scenario's base, x = 0
    - {name: back, base_xyz: [1.4, 0, 0], base_yaw_deg: 180}  # 10 cm in from the far edge
