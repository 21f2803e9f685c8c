/* dbindex.h: the JSON listing of an extract database (GET /api/index). */
#ifndef DBINDEX_H
#define DBINDEX_H
#include <stddef.h>

/* Lists every <name>.pvd under root (up to 3 directories deep, hidden names and symlinks
 * leaving root skipped): its steps (file step number, time, .pvtp), each step's pieces
 * (rank, .vtp, byte size, counts of points, verts, lines, polys read from the piece's XML
 * head), the point and cell arrays declared by the .pvtp files, and the scenes sidecar
 * (insitu_scenes.json beside the .pvd) when there is one.  Paths are relative to root.
 * 0 and a malloc'd NUL-terminated JSON text in *out; -1 when out of memory. */
int ivd_index_json(const char *root, char **out, size_t *len);

#endif
