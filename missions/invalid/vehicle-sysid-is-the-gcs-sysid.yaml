# A vehicle listed with the ground station's own sysid, which never is a vehicle.
name: bad
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots:
  - {x: 12, y: 40}
vehicles:
  count: 2
  sysids: [1, 200]
link: {gcs_sysid: 200}
