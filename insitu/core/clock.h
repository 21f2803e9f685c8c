/* core/clock.h -- a monotonic clock, and the kernels' thread count. */
#ifndef INSITU_CLOCK_H
#define INSITU_CLOCK_H

#include "status.h"

/* Seconds since an arbitrary origin (monotonic). */
double ins_now(void);


/* Worker threads for the kernels (OpenMP).  Set from output.threads by the
 * context; the default is the cores of the node divided by the ranks on it,
 * so an MPI job that already fills the cores does not oversubscribe them. */
int ins_threads_get(void);
void ins_threads_set(int n);
/* End the calling thread's OpenMP team (its workers exit instead of spinning,
 * then sleeping, until the next parallel region): the context calls it after
 * every step that ran the library's parallel work (output.release_threads). */
void ins_threads_release(void);

#endif
