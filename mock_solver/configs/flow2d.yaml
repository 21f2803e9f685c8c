# Default config of the mock solver's `flow2d` problem (built into the binary;
# pass --config FILE to use another).  Keys: docs/config.md, docs/sampling.md,
# docs/rendering.md.
# The flow problem's cylinder wake on a planar mesh (one layer of quads in
# z = 0): the plane coloured by the stream function of the flow with a vector
# grid of the velocity over it, drawn from above as PNG stills; dye
# streaklines from three injectors upstream (in the files); a probe in the
# wake.
output:
  dir: out
  every: 10
  compress: true
extracts:
  plane:
    type: surface
    fields: [velocity_stream_function, velocity, vorticity]
  arrows:
    type: vector_grid
    vector: velocity
    plane: {origin: [-2, -3, 0], u: [12, 0, 0], v: [0, 6, 0]}
    dims: [40, 20]
  dye:
    type: particles
    seeds: {points: [[-3, -0.3, 0], [-3, 0.0, 0], [-3, 0.3, 0]]}
    release_every: 0.2
    streaklines: true
    paths: false
  wake:
    type: probes
    fields: [velocity, pressure]
    points: [[4.0, 0.0, 0.0]]
scenes:
  stream:
    extracts: [plane, arrows]
    every: 50
    title: "planar flow past a cylinder: stream function and velocity arrows"
    color_by: {field: velocity_stream_function, range: [-2.5, 2.5], colormap: cool_warm}
    camera: {fit: true, direction: [0, 0, 1], up: [0, 1, 0], view_angle: 30, zoom: 2.2}
    image: {width: 1280, height: 720}
    recorder: {type: png, path: 'stream/frame_%04d.png'}
