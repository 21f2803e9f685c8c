# Default config of the mock solver's `flow` problem (built into the binary;
# pass --config FILE to use another).  Keys: docs/config.md, docs/sampling.md,
# docs/rendering.md.
# Flow past a cylinder (D = 1, U = 1) shedding vortices at St = 0.21: a cut
# plane coloured by pressure and vorticity isosurfaces as a movie, a vector
# grid, a particle rake upstream of the cylinder (both drawn from above as PNG
# stills), and a probe in the wake whose dominant frequency gives back the
# Strouhal number; that probe's cross-flow velocity v is also drawn as a
# time-history plot next to the movie (queries and plots: docs/config.md).
output:
  dir: out
  every: 10
  compress: true
extracts:
  skin:
    type: surface
    fields: [velocity, pressure, vorticity]
  cut:
    type: cutplane
    point: [0, 0, 0.5]
    normal: [0, 0, 1]
    fields: [pressure, vorticity, velocity]
  vort:
    type: isosurface
    field: vorticity
    values: [-0.5, 0.5]
    fields: [pressure]
  arrows:
    type: vector_grid
    vector: velocity
    plane: {origin: [-2, -3, 1], u: [12, 0, 0], v: [0, 6, 0]}
    dims: [20, 20]
    fields: [pressure]
  rake:
    type: particles
    seeds: {line: {from: [-3, -1, 1], to: [-3, 1, 1], count: 9}}
    release_every: 2.0
    time_lines: true
    fields: [velocity]
  wake:
    type: probes
    fields: [velocity, pressure]
    points: [[4.0, 0.0, 1.0]]
queries:
  wake_v: {probe: wake, signal: p0_velocity_y}
plots:
  wake_v:
    queries: [wake_v]
    every: 100
    title: "flow past a cylinder: cross-flow velocity v at the wake probe (4, 0, 1)"
    image: {width: 800, height: 360}
scenes:
  flow:
    extracts: [cut, vort]
    every: 4
    title: "flow past a cylinder: pressure on z = 0.5, vorticity isosurfaces"
    color_by: {field: pressure, range: running, colormap: cool_warm}
    camera: {fit: true, direction: [0.3, -1.0, 1.4], up: [0, 0, 1], view_angle: 30}
    image: {width: 800, height: 450}
    recorder: {type: video, path: flow.mp4, fps: 30, inbetween: 2}
    aliasing: {strouhal: 0.21, velocity: 1.0, length: 1.0}
  vectors:
    extracts: [arrows, rake]
    every: 20
    title: "flow past a cylinder: velocity arrows on z = 1, particle paths and time lines"
    color_by: {field: velocity, component: magnitude, range: [0, 1.6], colormap: viridis}
    camera: {fit: true, direction: [0.0, -0.35, 1.0], up: [0, 1, 0], view_angle: 30, zoom: 1.6}
    image: {width: 1280, height: 720}
    recorder: {type: png, path: 'vectors/frame_%04d.png'}
