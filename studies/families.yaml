# The optimiser benchmark: every planner on five families of generated layouts
# (bee_gcs/sweep/families.py), 10 held-out layouts each (seeds 1000-1009; the
# default planner was developed on other generators and seeds 0-9). One run per
# layout and planner, seeded with the layout's seed.
name: families
description: Every planner on five families of held-out layouts.
missions:
  - {family: uniform, layouts: 10, first_layout: 1000}
  - {family: clusters, layouts: 10, first_layout: 1000}
  - {family: adversarial, layouts: 10, first_layout: 1000}
  - {family: far, layouts: 10, first_layout: 1000}
  - {family: line, layouts: 10, first_layout: 1000}
algorithms: [abc-search, abc-levy-assign, abc-levy, abc, pso, pso-levy, lawnmower, greedy]
set:
  limits.max_steps: 600
seeds: layout
