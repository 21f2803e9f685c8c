# Default config of the mock solver's `acoustic` problem (built into the binary;
# pass --config FILE to use another).  Keys: docs/config.md.
output:
  dir: out
  every: 10
  compress: true
extracts:
  skin:
    type: surface
    fields: [pressure, scattered_pressure, displacement]
