# Search with rough estimates: the paper's grid and vehicles, but the experts'
# hotspots are uncertain (sigma_m, 1-sigma metres) and some may not exist
# (p_exists). The search area is a valley drawn in a GIS (GeoJSON beside this
# file) with its lake as a hole, and an inline no-fly zone round a radio mast.
# A pass over a true hotspot sees it with probability p_detect.
name: search-uncertain
grid: {size: [100, 100], cell_m: 10.0}
origin: {lat: -3.4653, lon: -62.2159, alt_m: 60.0}
start: [50, 2]
survey_altitude_m: 30
cover_radius: 3
max_step: 5
cruise_speed_mps: 8
sensing: {detect_radius_m: 30, p_detect: 0.8}
search_area:
  file: search-uncertain.area.geojson
  no_fly:
    - [[-3.4634913, -62.2096004], [-3.4634913, -62.2092404], [-3.4631296, -62.2092404], [-3.4631296, -62.2096004]]
hotspots:
  - {x: 12, y: 40, weight: 2.0, sigma_m: 10}
  - {x: 25, y: 78, weight: 1.0, sigma_m: 30}
  - {x: 33, y: 15, weight: 1.5, sigma_m: 0, p_exists: 0.8}
  - {x: 41, y: 55, weight: 1.0, sigma_m: 60}
  - {x: 12, y: 85, weight: 1.0, sigma_m: 30, p_exists: 0.6}
  - {x: 57, y: 33, weight: 2.5, sigma_m: 10}
  - {x: 63, y: 87, weight: 1.0, sigma_m: 30}
  - {x: 70, y: 12, weight: 1.0, sigma_m: 60, p_exists: 0.8}
  - {x: 77, y: 61, weight: 3.0, sigma_m: 10}
  - {x: 88, y: 25, weight: 1.0, sigma_m: 30}
  - {x: 86, y: 70, weight: 1.5, sigma_m: 0}
  - {x: 18, y: 63, weight: 1.0, sigma_m: 30, p_exists: 0.8}
  - {x: 48, y: 95, weight: 2.0, sigma_m: 60}
  - {x: 52, y: 70, weight: 1.0, sigma_m: 10}
  - {x: 85, y: 45, weight: 1.0, sigma_m: 30, p_exists: 0.6}
  - {x: 30, y: 34, weight: 1.0, sigma_m: 10}
  - {x: 66, y: 50, weight: 1.5, sigma_m: 30}
  - {x: 5, y: 20, weight: 1.0, sigma_m: 60}
  - {x: 96, y: 5, weight: 1.0, sigma_m: 10, p_exists: 0.8}
  - {x: 38, y: 82, weight: 2.0, sigma_m: 30}
vehicles:
  count: 5
  connect: [udpin:0.0.0.0:14550]
limits: {max_steps: 3000}
seed: 0
