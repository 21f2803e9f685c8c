output:
  dir: out
 every: 5
