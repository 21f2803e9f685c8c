/* extracts/probes.h -- the `probes` extract's checks for the context. */
#ifndef INSITU_PROBES_H
#define INSITU_PROBES_H

#include "extract.h"

/* Aliasing check of a `probes` extract's signals so far (the rendering
 * issue's ins_alias_check with the probe cadence): number of signals with a
 * strong dominant frequency sampled fewer than min_samples times per period;
 * warns on rank 0 when verbose.  Also run at the end of the run. */
int ins_probe_check_aliasing(ins_extract *ex);
/* End of run (ins_context_destroy): write the probe set's _frequency.csv on
 * rank 0; INS_ERR_IO (message in ctx->err) when it cannot be written.  Once;
 * INS_OK for an extract that is not a probe set. */
ins_status ins_probe_report(ins_context ctx, ins_extract *ex);

/* ins_get_probe_frequency for runtime/context.c (messages in ctx->err). */
ins_status ins_probes_frequency(ins_context ctx, const char *probe_set, int index, double *hz);

/* The latest sample of signal `label` (a CSV column name such as
 * p0_velocity_y) of probe set ex; NaN before the first.  Local, no message:
 * INS_ERR_ARG when ex is not a probe set or has no such signal. */
ins_status ins_probes_signal(ins_extract *ex, const char *label, double *v);

#endif
