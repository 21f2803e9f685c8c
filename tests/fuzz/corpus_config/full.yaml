output:
  dir: "results/run 1"
  every: 10
  compress: no
  max_failures: 2
  threads: 4
extracts:
  skin:
    type: surface
    fields:
      - pressure
      - velocity_magnitude
    feature_angle: 45.5
    every: 2
    displacement_field: displacement
    displacement_scale: 10
  iso:
    type: iso
    field: temperature
    values: [300, 350.0, 4e2]
  plane:
    type: cut
    origin: {x: 0, y: 0, z: 0}
    normal: [0, 0, 1]
