/* exo_ncheck.h -- checks of a netCDF file before the Exodus library reads it
 * (see exo_ncheck.c). */
#ifndef EXO_NCHECK_H
#define EXO_NCHECK_H
#include <stddef.h>

/* 0: the file is as long as its header says; 1: not a classic netCDF file (not
 * checked); -1: truncated or malformed header, message in msg.  *bytes: the
 * file's size (when it could be read). */
int exo_nc_check_size(const char *path, char *msg, size_t len, long long *bytes);

/* 0: every global attribute and variable the Exodus library reads into a
 * fixed-size buffer has the shape the Exodus format gives it (or the file is
 * not netCDF at all: ex_open reports that); -1: one does not, message in msg. */
int exo_nc_check_layout(const char *path, char *msg, size_t len);

#endif
