# Default config of the mock solver's `acoustic` problem (built into the binary;
# pass --config FILE to use another).  Keys: docs/config.md.
# The paper's PING picture: total-pressure isosurfaces, a horizontal cut plane,
# the mesh edges, and the body drawn with its displacements magnified 3000
# times, coloured by the fluid pressure.
output:
  dir: out
  every: 2            # ~16 states per wave period on the default grid
  compress: true
  async: true         # a background thread compresses and writes the files (docs/config.md)
  overlap: true       # the output steps run on a library thread beside the solver
extracts:
  p_iso:
    type: isosurface
    field: pressure
    values: [-0.6, 0.6]
    fields: [scattered_pressure]
  horizontal:
    type: cutplane
    point: [0, 0, 0]
    normal: [0, 0, 1]
    fields: [pressure, incident_pressure, scattered_pressure]
  mesh_edges:
    type: edges
    feature_angle: 30
  body:
    type: reference
    material: 2
    fields: [pressure, displacement]
    displacement_field: displacement
    displacement_scale: 3000
scenes:
  # The paper's Fig. 11: pressure isosurfaces around the body, whose skin is
  # drawn with its displacements magnified 3000 times, on a horizontal cut.
  ping:
    extracts: [horizontal, p_iso, body, mesh_edges]
    every: 2
    title: "acoustic scattering: total pressure, body displacement x 3000"
    color_by: {field: pressure, range: [-1.5, 1.5], colormap: cool_warm}
    camera: {fit: true, direction: [0.6, -1.0, 0.8], up: [0, 0, 1], view_angle: 30}
    image: {width: 800, height: 450}
    recorder: {type: video, path: acoustic.mp4, fps: 24}
