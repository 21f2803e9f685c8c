/* runtime/reload.h -- a new config during the run (reload.c). */
#ifndef INSITU_RELOAD_H
#define INSITU_RELOAD_H

#include "status.h"

/* output.reload: at each step rank 0 compares the config file's modification
 * time and broadcasts a change, which is applied as ins_context_reconfigure.
 * Collective; nothing when output.reload is off. */
ins_status ins_reload_check(ins_context ctx);
/* Free the configs retired by reloads (context destruction). */
void ins_reload_free(ins_context ctx);

#endif
