/* output/vtp_priv.h -- what the .vtp encoder (vtp.c) shares with the series
 * writer (series.c): array declarations and the encoder itself. */
#ifndef INSITU_VTP_PRIV_H
#define INSITU_VTP_PRIV_H
#include "polydata.h"

/* The byte order the files declare (the machine's own). */
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
#define INS_BYTE_ORDER "BigEndian"
#else
#define INS_BYTE_ORDER "LittleEndian"
#endif


/* An array declaration.  Under MPI every rank learns the union of all ranks'
 * declarations: the .pvtp declares it, and a piece that lacks an array (a rank
 * with no geometry may declare nothing) writes it filled, because VTK's
 * parallel reader rejects pieces missing a declared array. */
typedef struct decl {
  char name[INS_NAME_MAX];
  int32_t cell, ncomp, type, pad;
} decl;

typedef struct decls {
  int np, nc;
  decl p[32], c[32];
} decls;

/* VTK type name of a dtype. */
const char *ins_vtk_type(ins_dtype t);
/* XML attribute text: escape the five special characters. */
const char *ins_xml_attr(char *buf, size_t len, const char *s);
/* One .vtp, atomically; `more`: declarations of arrays this piece lacks, written filled. */
ins_status ins_vtp_write_decl(ins_err *e, const char *path, const ins_polydata *pd, bool sync, const decls *more,
                            bool compress, int64_t *bytes, double *t_encode);
#endif
