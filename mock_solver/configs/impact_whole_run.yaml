# insitu-render config for the impact problem's database (scripts/demo.sh):
#   insitu-render out/impact --config mock_solver/configs/impact_whole_run.yaml
# The default run's movie coloured by plastic strain over the fixed range
# [0, 1]; after the run the range of the whole simulation is known (Eq. 16
# over every step and piece: range: whole_run), so the colours use all of the
# map.  The database holds every 5th step (output.every: 5 of the run): a key
# frame each, with 4 in-between frames before it.
scenes:
  impact_whole_run:
    extracts: [skin]
    every: 5
    inbetween: 4
    title: "impact: effective plastic strain, range of the whole run"
    color_by: {field: plastic_strain, range: whole_run, colormap: viridis, cutoff: 0.02}
    camera: {fit: true, direction: [1.0, -1.6, 0.9], up: [0, 0, 1], view_angle: 28}
    image: {width: 640, height: 480}
    recorders:
      - {type: video, path: impact_whole_run.mp4, fps: 30}
      - {type: png, path: 'impact_whole_run/frame_%04d.png'}
