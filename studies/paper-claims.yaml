# The paper's baselines on its two missions: are standard ABC and PSO stuck on
# the adversarial case, does PSO-Levy perform poorly?
name: paper-claims
description: The paper's algorithm and its baselines on the paper's two missions.
missions:
  - file: ../missions/paper-20-hotspots.yaml
  - file: ../missions/paper-adversarial.yaml
algorithms: [abc-levy, abc, pso, pso-levy, abc-levy-assign, abc-search]
set:
  limits.max_steps: 600
seeds: 30
