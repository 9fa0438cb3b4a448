# Geodetic input: the field and obstacle as [lon_deg, lat_deg] (WGS84), the infected plants
# in a CSV exported from a scouting app (columns id, lon_deg, lat_deg, severity).
name: geodetic-csv
origin: {lat_deg: 48.8566, lon_deg: 2.0522, alt_amsl_m: 60.0}
coordinates: geodetic
field: [[2.0522, 48.8566], [2.05465293, 48.85651005], [2.05492554, 48.85767904],
        [2.05247255, 48.85785891]]
obstacles:
  - name: pump-house
    polygon: [[2.05342648, 48.85704961], [2.0538353, 48.8570496], [2.05383531, 48.85731937],
              [2.05363089, 48.85718449], [2.05342648, 48.85731937]]
infected_points_csv: pests.csv
home: [2.05235, 48.85665]
vehicle: {spray_radius_m: 3.5, spray_speed_m_s: 4.0, spray_altitude_m: 3.5}
spray: {flow_l_min: 2.0}
flight: {autopilot: ardupilot, connection: "udpin://0.0.0.0:14550", mode: mission, end: rtl}
