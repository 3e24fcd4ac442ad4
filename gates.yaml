# racepath embedded default track: a Red Bull Air Race-style course over the water
# of a corniche (Abu Dhabi style venue). Schema: docs/gates.md
track: Corniche Air Race (racepath default)
origin: {lat: 24.4539, lon: 54.3773, alt: 2.0}   # WGS84 deg, m above ellipsoid (ground/water level)
laps: 2
pylon_height: 25.0          # m, default for every pylon
order: [G1, G2, G3, G4, G5, G6, G7, G8, G9]
gates:
  - id: G1                  # start/finish gate, heading north
    colour: blue
    pylons:
      - {lat: 24.4539000, lon: 54.3772310}
      - {lat: 24.4539000, lon: 54.3773690}
  - id: G2
    colour: blue
    pylons:
      - {lat: 24.4573307, lon: 54.3774825}
      - {lat: 24.4573307, lon: 54.3776107}
  - id: G3                  # knife-edge gate
    colour: red
    pylons:
      - {lat: 24.4604054, lon: 54.3770882}
      - {lat: 24.4603951, lon: 54.3772159}
  - id: G4
    colour: blue
    maneuver_after: high_g_turn     # 180 deg turn to the right, ~8-9 g
    pylons:
      - {lat: 24.4631087, lon: 54.3776748}
      - {lat: 24.4631087, lon: 54.3778129}
  - id: G5                  # heading south after the high-g turn
    colour: blue
    pylons:
      - {lat: 24.4629281, lon: 54.3806190}
      - {lat: 24.4629281, lon: 54.3804908}
  - id: G6
    colour: red
    pylons:
      - {lat: 24.4602196, lon: 54.3810184}
      - {lat: 24.4602196, lon: 54.3808804}
  - id: G7
    colour: red
    pylons:
      - {lat: 24.4576918, lon: 54.3806189}
      - {lat: 24.4576918, lon: 54.3804907}
  - id: G8
    colour: blue
    pylons:
      - {lat: 24.4551639, lon: 54.3808210}
      - {lat: 24.4551639, lon: 54.3806830}
  - id: G9
    colour: blue
    maneuver_after: vertical_turn   # vertical turning maneuver back to G1
    pylons:
      - {lat: 24.4524555, lon: 54.3805300}
      - {lat: 24.4524555, lon: 54.3803821}
