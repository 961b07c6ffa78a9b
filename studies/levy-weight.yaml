# The paper's LevyWeight study: abc-levy on the paper's mission, 30 seeds per
# LevyWeight, with the coverage heat maps of the paper's four-panel figure.
name: levy-weight
description: Steps to cover all 20 hotspots against the paper's LevyWeight (Algorithm 1).
missions:
  - file: ../missions/paper-20-hotspots.yaml
algorithms: [abc-levy]
set:
  limits.max_steps: 600
grid:
  algorithm.levy_weight: [1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 8.0]
seeds: 30
keep_visits: true
