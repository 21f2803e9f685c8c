/* runtime/reload.h -- a new config during the run (reload.c). */
#ifndef INSITU_RELOAD_H
#define INSITU_RELOAD_H

#include "status.h"

/* output.reload: at each step rank 0 compares the config file's modification
 * time and broadcasts a change, which is applied as ins_context_reconfigure.
 * Collective; nothing when output.reload is off. */
ins_status ins_reload_check(ins_context ctx);
/* output.live.edit: a config sent by a viewer page (rank 0's live server) is
 * broadcast and applied the same way, its outcome sent back to the pages.
 * Collective (one broadcast per step while output.live.edit is on). */
ins_status ins_live_edit_check(ins_context ctx, int64_t step);
/* Free the configs retired by reloads (context destruction). */
void ins_reload_free(ins_context ctx);

#endif
