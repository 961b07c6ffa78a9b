# Search and rescue after a landslide: the last-known positions of hikers are
# given in WGS84 by the rescue coordinator; the most recent sightings weigh
# most. A 2 km x 1.5 km valley in 20 m cells, 8 vehicles from the rescue base.
name: search-and-rescue
grid: {size: [100, 75], cell_m: 20.0}
origin: {lat: 46.5210, lon: 7.9620, alt_m: 1450.0}
start: [5, 5]
survey_altitude_m: 40
cover_radius: 2.5
max_step: 4
cruise_speed_mps: 10
hotspots:
  - {lat: 46.5290, lon: 7.9710, weight: 5.0}
  - {lat: 46.5305, lon: 7.9802, weight: 4.0}
  - {lat: 46.5251, lon: 7.9850, weight: 3.0}
  - {lat: 46.5330, lon: 7.9645, weight: 2.0}
  - {lat: 46.5262, lon: 7.9751, weight: 2.0}
  - {lat: 46.5218, lon: 7.9699, weight: 1.0}
  - {x: 92, y: 70, weight: 1.0}
  - {x: 60, y: 45, weight: 1.0}
  - {x: 75, y: 20, weight: 1.5}
vehicles: {count: 8}
algorithm: {name: abc-levy-assign}
limits: {max_steps: 2000, max_flight_time_s: 1500}
safety: {min_separation_m: 8, reserve_battery_pct: 30, min_battery_pct: 60}
