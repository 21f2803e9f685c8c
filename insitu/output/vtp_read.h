/* output/vtp_read.h -- reading the extract database back (insitu-render): the
 * .pvd series of an extract, the pieces of a step's .pvtp, and the .vtp
 * pieces (binary appended data, raw or in VTK's zlib blocks) as written by
 * output/vtp.c.  XML by expat; blocks inflated by libdeflate or zlib. */
#ifndef INSITU_VTP_READ_H
#define INSITU_VTP_READ_H

#include "polydata.h"

typedef struct ins_series_entry {
  double time;
  int64_t step;        /* from the file name (..._sNNNNNNNN.pvtp) */
  char file[1024];     /* the .pvtp, relative to the .pvd's folder */
} ins_series_entry;

/* The entries of a .pvd, in file order; *out allocated (ins_free). */
ins_status ins_pvd_read(ins_err *e, const char *path, ins_series_entry **out, int *n);
/* The piece sources of a .pvtp (relative to its folder), *out allocated: an
 * array of n strings of 1024 characters. */
ins_status ins_pvtp_read(ins_err *e, const char *path, char (**out)[1024], int *n);
/* Append the piece in the .vtp at path to pd (its point ids shifted by the
 * points already there; arrays of the same name are extended).  Arrays other
 * than the first piece's are left out. */
ins_status ins_vtp_read(ins_err *e, const char *path, ins_polydata *pd);

#endif
