extracts:
  skin:
    type: surface
    fields: [pressure]
    type: iso
