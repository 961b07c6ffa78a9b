# Position uncertainty: every hotspot of the paper's mission is an expert's
# estimate with a 1-sigma error of sigma_m metres (10 m cells), the truth drawn
# per seed (bee_gcs/truth.py). abc-search searches about the estimates;
# abc-levy-assign and greedy fly to the estimates as if they were exact.
name: uncertainty
description: Hotspot position uncertainty (sigma_m) on the paper's mission.
missions:
  - file: ../missions/paper-20-hotspots.yaml
algorithms: [abc-search, abc-levy-assign, greedy]
set:
  limits.max_steps: 600
grid:
  hotspots.sigma_m: [0.0, 10.0, 30.0, 60.0]
seeds: 10
