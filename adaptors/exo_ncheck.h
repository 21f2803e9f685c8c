/* exo_ncheck.h -- size check of netCDF classic files (see exo_ncheck.c). */
#ifndef EXO_NCHECK_H
#define EXO_NCHECK_H
#include <stddef.h>

/* 0: the file is as long as its header says; 1: not a classic netCDF file (not
 * checked); -1: truncated or malformed header, message in msg. */
int exo_nc_check_size(const char *path, char *msg, size_t len);

#endif
