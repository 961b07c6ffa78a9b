# Uncertain estimates, the camera and a search area, each value out of its range.
name: bad
grid: {size: [100, 100], cell_m: 111.32}
origin: {lat: 0.0, lon: 0.0, alt_m: 0}
start: [50, 50]
sensing: {detect_radius_m: 0, p_detect: 1.5}
search_area:
  polygon: [[0.01, 0.01], [91, 0.05], [0.05, 0.09], [0.09, 0.09, 10]]
  no_fly: [[[0.04, 0.04], [0.04, "0.06"], [0.06, 0.06]]]
hotspots:
  - {x: 12, y: 40, sigma_m: -5}
  - {x: 20, y: 40, p_exists: 0}
  - {lat: 0.03, lon: 0.03, p_exists: 1.2}
vehicles: {count: 5}
