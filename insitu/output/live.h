/* output/live.h -- output.live: the extract states of a running simulation,
 * streamed to insitu-view pages over a WebSocket from rank 0 (docs/viewer.md,
 * "Live mode").
 *
 * The stream is the extract database itself: when a step's files are
 * complete on every rank (the step enters the series), rank 0 notes it
 * (ins_live_note, a few bytes under no lock), and at the end of the step hands
 * the latest entry of every extract to the server thread as one state
 * (ins_live_publish: one small allocation and a mutex; the thread is woken only
 * when a viewer is connected).  The server thread (viewer/ivhttp.c, asleep in
 * poll) reads the state's .vtp pieces from the output directory when a viewer
 * needs them, and sends them as they are on disk; each viewer has a ring of
 * output.live.queue states, the oldest dropped when it is full.  The solver
 * never waits for a viewer, makes no MPI call for the stream and does no extra
 * encoding; with no viewer connected nothing is read or sent. */
#ifndef INSITU_LIVE_H
#define INSITU_LIVE_H

#include "config.h"
#include "extract.h"

/* Reads output.live (out: the output map, or NULL) into ctx->live_cfg. */
ins_status ins_live_parse(ins_context ctx, const ins_cfg *cfg, ins_cfg_node *out);
/* Rank 0, at context creation when output.live is on: the token, the token
 * file (<output.dir>/live.token, mode 0600), the server and its thread, the
 * address printed once.  A server that cannot start (port in use, a library
 * built without libwebsockets) is a warning: the run goes on without it.
 * Returns an error only for what the caller must know (none today): INS_OK. */
ins_status ins_live_start(ins_context ctx);
/* Rank 0: extract `name`'s series has an entry for `step` (at `time`) whose
 * files are those of `file_step`, complete on every rank. */
void ins_live_note(ins_context ctx, const char *name, int64_t step, double time,
                   int64_t file_step);
/* Rank 0, at the end of a step: the notes since the last call, with the
 * latest entry of every other extract, become one state for the viewers. */
void ins_live_publish(ins_context ctx);
/* The calling rank's figures (zero except on rank 0 with a server). */
void ins_live_stats(ins_context ctx, ins_stats *s);
/* output.live.edit (rank 0): a config a page sent since the last call (NULL:
 * none; free with ins_free); the config now in force (served at
 * /api/config); the outcome of the last one taken, sent to the pages. */
char *ins_live_take_config(ins_context ctx);
void ins_live_set_config(ins_context ctx, const char *text);
void ins_live_config_result(ins_context ctx, int64_t step, bool ok, const char *msg);
/* Stops the server (closes the viewers) and frees it.  NULL server is fine. */
void ins_live_stop(ins_context ctx);

#endif
