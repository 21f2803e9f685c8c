k: "esc\x41\0\u00e9"
q: 'it''s'
block: |
  line1
  line2
fold: >
  a
  b
