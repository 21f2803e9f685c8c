extracts:
  skin:
    type: surface
    fields: [pressure, velocity
    feature_angle: 30
