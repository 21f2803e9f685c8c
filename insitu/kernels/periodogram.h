/* kernels/periodogram.h -- the dominant frequency of a time history, and the aliasing check (Eq. 17). */
#ifndef INSITU_PERIODOGRAM_H
#define INSITU_PERIODOGRAM_H

#include "status.h"
#include <stdbool.h>

/* Dominant frequency (cycles per time unit) of samples y at strictly
 * increasing, possibly uneven times t: the peak of the Lomb-Scargle
 * periodogram after removing mean and linear trend, refined by golden-section
 * search.  *power (may be NULL): peak power as a fraction of the variance (1
 * for a pure sine).  INS_ERR_STATE for fewer than 8 samples or a constant
 * signal. */
ins_status ins_probe_frequency(ins_err *e, const double *t, const double *y, int64_t n,
                               double *freq, double *power);
/* Temporal aliasing (Eq. 17): samples per period of frequency f at key frames
 * every dt_key (*samples), and the interval that gives min_samples
 * (*dt_needed); true when there are fewer than min_samples. */
bool ins_alias_check(double f, double dt_key, double min_samples, double *samples,
                     double *dt_needed);

#endif
