output:
  dir: out
  every: 5            # write extracts every 5 steps
extracts:
  skin:
    type: surface
    fields: [pressure, velocity]
    feature_angle: 30
