/* core/threads.c -- the number of threads the kernels use (output.threads). */
#include "clock.h"
#ifdef _OPENMP
#include <omp.h>
#endif

static int g_threads = 1;
int ins_threads_get(void) { return g_threads; }
void ins_threads_set(int n) { g_threads = n > 0 ? n : 1; }

/* libgomp's idle workers spin (GOMP_SPINCOUNT, OMP_WAIT_POLICY: read once when
 * the runtime loads, so a library cannot set them) before they sleep.  Pausing
 * the host device ends the calling thread's team: its workers are joined, and
 * the next parallel region starts new ones.  Nothing inside a parallel region
 * (the pause would fail there anyway). */
void ins_threads_release(void) {
#ifdef _OPENMP
  if (!omp_in_parallel()) (void)omp_pause_resource_all(omp_pause_soft);
#endif
}
