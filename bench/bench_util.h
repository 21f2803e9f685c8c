/* Helpers shared by the benchmarks of bench/: export of a tu_box mesh with
 * arrays as .vtu for the VTK peer (bench/vtk_peer.py), running the peer and
 * reading its JSON line, and the table/JSON output of one measurement. */
#ifndef INS_BENCH_UTIL_H
#define INS_BENCH_UTIL_H
#include "testutil.h"
#include <stddef.h>

typedef struct bu_array {
  const char *name;
  int ncomp;
  const double *data; /* ncomp per item */
} bu_array;

/* Write the box as an appended raw .vtu with point and cell arrays (Float64). */
void bu_write_vtu(const char *path, const tu_box *b, const bu_array *pa, int npa,
                  const bu_array *ca, int nca);
/* Run a shell command and keep the first line of its stdout in buf ("" on failure). */
void bu_run_peer(const char *cmd, char *buf, size_t len);
/* Number `key` inside the object "obj": {...} of the peer's JSON line (NaN if absent). */
double bu_json(const char *js, const char *obj, const char *key);
/* Table header, and one measurement: a table row on stdout and a JSON object on stderr. */
void bu_header(void);
void bu_emit(const char *op, long long n, int threads, double s, double peer, const char *peer_name);
/* A number for a JSON line: "null" when not finite (rotating static buffers). */
const char *bu_j(double v);
/* Peak resident set of this process in MB. */
double bu_peak_rss_mb(void);
#endif
