# Default config of the mock solver's `impact` problem (built into the binary;
# pass --config FILE to use another).  Keys: docs/config.md.
# Coordinates move with the solver (Lagrangian), so the surface needs no
# displacement_field; set one with displacement_scale to exaggerate the dent.
output:
  dir: out
  every: 5
  compress: true
extracts:
  skin:
    type: surface
    fields: [displacement, velocity, plastic_strain]
    feature_angle: 30
