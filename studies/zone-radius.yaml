# The no-hotspot-zone radius of abc-levy (the Results section's escape rule):
# a bee with no open hotspot within this many cells heads for the nearest one.
# 0 is the default, twice the cover radius.
name: zone-radius
description: abc-levy's no-hotspot-zone radius on the paper's two missions.
missions:
  - file: ../missions/paper-20-hotspots.yaml
  - file: ../missions/paper-adversarial.yaml
algorithms: [abc-levy]
set:
  limits.max_steps: 600
grid:
  algorithm.params.zone_radius: [3.0, 6.0, 10.0, 15.0, 25.0, 40.0]
seeds: 20
