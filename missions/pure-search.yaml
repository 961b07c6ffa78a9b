# A pure search: nobody knows where the hotspots are, only that about two are
# somewhere in the area. The survey sweeps it until the swarm is 99 % sure that
# none remains undetected (docs/MISSION.md, "How sure a search must be").
name: pure-search
grid: {size: [40, 40], cell_m: 10.0}
origin: {lat: -3.4653, lon: -62.2159, alt_m: 60.0}
start: [20, 0]
survey_altitude_m: 30
cover_radius: 3
max_step: 5
cruise_speed_mps: 8
sensing: {p_detect: 0.8}
search: {unlisted_expected: 2, confidence: 0.99}
hotspots: []
vehicles: {count: 3}
limits: {max_steps: 600}
