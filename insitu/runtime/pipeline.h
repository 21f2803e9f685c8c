/*
 * pipeline.h -- overlapped output steps (pipeline.c, output.overlap: true):
 * the step's extracts and scenes run on a library thread on a copy of the
 * solver's arrays while the solver goes on.
 */
#ifndef INSITU_PIPELINE_H
#define INSITU_PIPELINE_H

#include "status.h"

typedef struct ins_pipeline ins_pipeline;

/* Start the output thread (ctx->pipe), or leave ctx->pipe NULL with a warning
 * when MPI was not initialised with MPI_THREAD_MULTIPLE.  Local. */
ins_status ins_pipeline_create(ins_context ctx);
/* Every public call but ins_execute/ins_last_error starts here: wait for the
 * step in flight (no-op when not overlapping). */
void ins_pipeline_enter(ins_context ctx);
/* After ins_pipeline_enter and the commit: return the unreported failure of
 * an earlier step (INS_OK if none; its record is what ins_last_error then
 * shows), and when `due`, copy the solver's arrays and hand this step's body
 * to the thread.  Every rank must make the same `due` decision. */
ins_status ins_pipeline_step(ins_context ctx, bool due, ins_status (*body)(ins_context));
/* ins_execute of a step with nothing due (no extract's or scene's cadence
 * names it, whatever their state): note the step and time and return true
 * without waiting for the step in flight, which may so run over several
 * solver steps.  The ctx fields such a call sets (step, time, the previous
 * call's time, the step count) are set when the thread is next waited for,
 * and failures of the step in flight are returned by the next call that
 * waits -- the same call on every rank.  False (nothing noted) before the
 * commit or when not overlapping. */
bool ins_pipeline_defer(ins_context ctx, int64_t step, double time);
/* The message ins_last_error shows after an overlapped ins_execute (NULL:
 * ctx->err). */
const char *ins_pipeline_shown_error(ins_context ctx);
/* Wait for the last step and return its unreported failure (in ctx->err). */
ins_status ins_pipeline_finish(ins_context ctx);
/* Stop the thread and free (after ins_pipeline_finish). */
void ins_pipeline_destroy(ins_context ctx);

#endif
