probes:
  - name: a
    at: [0, 1, 2]
  - name: b
    nmae: c
