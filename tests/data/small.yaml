# A small field for end-to-end dry runs: a shed, a pond with a 3 m buffer, three clusters
# of infected plants (one beside the pond). About a minute of flight.
name: small-field
origin: {lat_deg: 21.0381, lon_deg: 105.7822, alt_amsl_m: 12.0}
field: [[0, 0], [80, 0], [80, 50], [0, 50]]
obstacles:
  - {name: shed, polygon: [[50, 30], [58, 30], [58, 38], [50, 38]]}
no_spray_zones:
  - {name: pond, polygon: [[28, 10], [36, 8], [40, 16], [32, 20]], buffer_m: 3.0}
home: [4, 4]
vehicle: {spray_radius_m: 3.0}
spray: {flow_l_min: 1.6}
infected_points: [
  [18.0, 14.0], [20.5, 16.0], [17.0, 18.5], [21.0, 12.5], [19.5, 19.0], [22.5, 15.0],
  [44.0, 12.0], [46.5, 14.0], [43.0, 15.5], [47.0, 11.0],
  [60.0, 22.0], [63.0, 24.5], [61.5, 27.0], [65.0, 22.5], [58.5, 25.5]
]
