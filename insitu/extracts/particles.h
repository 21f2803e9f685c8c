/* extracts/particles.h -- the `particles` extract's counters (tests, benchmarks). */
#ifndef INSITU_PARTICLES_H
#define INSITU_PARTICLES_H

#include "extract.h"

/* Counters of a `particles` extract (for tests and benchmarks): steps whose
 * previous velocity was kept near the particles only (out[0]) or in full
 * (out[1]), lookups that fell outside the kept nodes (out[2], over the run),
 * nodes kept at the last step (out[3]), lazy index checks run (out[4]),
 * index builds (out[5]), neighbourhood searches continued here for particles
 * or seeds of other ranks (out[6], over the run; MPI only), element-cache
 * misses served from the geometry kept across steps (out[7], over the run)
 * and times that geometry was dropped (out[8]: the mesh may have moved, was
 * committed again or its activity changed). */
#define INS_TRACE_NCOUNTERS 9
void ins_trace_counters(const ins_extract *ex, int64_t out[INS_TRACE_NCOUNTERS]);

#endif
