# The paper's Table 3 (Chen et al. 2025, Section 3.3): 20 medium everyday
# objects (bottles, cups, game controllers, mice, fruit: 0.2-1.5 dm^3) densely
# arranged on a long table, grasped one after another, up to three attempts a
# target; experiment 1 from the front of the table, experiment 2 from the back
# (the paper's mobile platform: here the arm base placed at either edge); a
# Robotiq 2F-85.  The paper reports the attempts and the success rate
# (successes / targets).  One trial is one whole clearing run of the 20 objects
# of sim/table3.yaml (egrasp_drake/apps/clearing.py: the target of each attempt
# is the remaining object nearest the arm base, the camera observes again
# before every attempt); both experiments of one index clear the same
# arrangement, each method sees the same arrangements and noise draws.
#   egrasp bench --grid paper_table3 --methods adaptive,paper,antipodal,pointnet --db table3.sqlite
#   egrasp report table3.sqlite --out report/table3/
name: paper_table3
scenario: ../table3.yaml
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
