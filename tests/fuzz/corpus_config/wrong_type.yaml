output:
  dir: out
  every: 5
extracts:
  skin:
    type: surface
    feature_angle: thirty
