/*
 * pipeline.h -- overlapped output steps (pipeline.c, output.overlap: true):
 * the step's extracts and scenes run on a library thread on a copy of the
 * solver's arrays while the solver goes on.
 */
#ifndef INSITU_PIPELINE_H
#define INSITU_PIPELINE_H

#include "internal.h"

typedef struct ins_pipeline ins_pipeline;

/* Start the output thread (ctx->pipe), or leave ctx->pipe NULL with a warning
 * when MPI was not initialised with MPI_THREAD_MULTIPLE.  Local. */
ins_status ins_pipeline_create(ins_context ctx);
/* Extracts that read a field the config does not name (a default such as
 * "velocity") declare it at parse time, so the copy includes it. */
ins_status ins_pipeline_need(ins_context ctx, const char *name);
/* Every public call but ins_execute/ins_last_error starts here: wait for the
 * step in flight (no-op when not overlapping). */
void ins_pipeline_enter(ins_context ctx);
/* After ins_pipeline_enter and the commit: return the unreported failure of
 * an earlier step (INS_OK if none; its record is what ins_last_error then
 * shows), and when `due`, copy the solver's arrays and hand this step's body
 * to the thread.  Every rank must make the same `due` decision. */
ins_status ins_pipeline_step(ins_context ctx, bool due, ins_status (*body)(ins_context));
/* The message ins_last_error shows after an overlapped ins_execute (NULL:
 * ctx->err). */
const char *ins_pipeline_shown_error(ins_context ctx);
/* Wait for the last step and return its unreported failure (in ctx->err). */
ins_status ins_pipeline_finish(ins_context ctx);
/* Stop the thread and free (after ins_pipeline_finish). */
void ins_pipeline_destroy(ins_context ctx);

#endif
