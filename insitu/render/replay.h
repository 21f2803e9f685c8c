/* render/replay.h -- re-rendering the scenes of a config from an extract
 * database (the insitu-render program; render/replay.c). */
#ifndef INSITU_REPLAY_H
#define INSITU_REPLAY_H
#include "insitu.h"

typedef struct ins_replay_opts {
  long inbetween;   /* >= 0: in-between frames of every scene (overrides the config); -1: the config's */
} ins_replay_opts;

/* Render every scene of ctx's config from the database in dir (the extracts'
 * .pvd series there), then close the recorders.  Collective. */
ins_status ins_replay_run(ins_context ctx, const char *dir, const ins_replay_opts *opt);
#endif
