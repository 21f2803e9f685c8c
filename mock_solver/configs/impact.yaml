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
scenes:
  # The paper's impact pictures: the surface coloured by effective plastic
  # strain with the colour map cut off at 10%, failing elements vanishing
  # smoothly between key states (in-between frames), as a movie ...
  impact:
    extracts: [skin]
    every: 2
    title: "impact: effective plastic strain, 10% cutoff"
    color_by: {field: plastic_strain, range: [0, 1], colormap: viridis, cutoff: 0.1}
    camera: {fit: true, direction: [1.0, -1.6, 0.9], up: [0, 0, 1], view_angle: 28}
    image: {width: 640, height: 480}
    recorder: {type: video, path: impact.mp4, fps: 30, inbetween: 3}
  # ... and as stills every 10 steps: PNG, and EXR with a depth channel.
  impact_stills:
    extracts: [skin]
    every: 10
    title: "impact: effective plastic strain, 10% cutoff"
    color_by: {field: plastic_strain, range: [0, 1], colormap: viridis, cutoff: 0.1}
    camera: {fit: true, direction: [1.0, -1.6, 0.9], up: [0, 0, 1], view_angle: 28}
    image: {width: 1024, height: 768}
    recorders:
      - {type: png, path: 'impact/frame_%04d.png'}
      - {type: exr, path: 'impact/frame_%04d.exr'}
