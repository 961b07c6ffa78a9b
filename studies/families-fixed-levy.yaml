# The adaptive LevyWeight's ablation: the default planner with its LevyWeight
# left as the mission gives it (adaptive_levy 0), on the layouts of families.yaml.
name: families-fixed-levy
description: abc-levy-assign with a fixed LevyWeight on the families' layouts.
missions:
  - {family: uniform, layouts: 10, first_layout: 1000}
  - {family: clusters, layouts: 10, first_layout: 1000}
  - {family: adversarial, layouts: 10, first_layout: 1000}
  - {family: far, layouts: 10, first_layout: 1000}
  - {family: line, layouts: 10, first_layout: 1000}
algorithms: [abc-levy-assign]
set:
  limits.max_steps: 600
  algorithm.params.adaptive_levy: 0
seeds: layout
