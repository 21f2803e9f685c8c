/* extracts/level_set.h -- what the isosurface and cutplane extracts share: both
 * are level sets cut by kernels/hex_cut.c (a cut plane is the zero level of the
 * signed distance to the plane). */
#ifndef INSITU_LEVEL_SET_H
#define INSITU_LEVEL_SET_H
#include "extract.h"
#include "hex_cut.h"
#include "planar.h"

/* Runs of a cutplane extract that reused its kept geometry (static
 * coordinates, unchanged activity; -1: not a cutplane extract). */
int64_t ins_cutplane_reused(const ins_extract *ex);
/* The kernel output behind an isosurface or cutplane extract (its polydata's
 * points and triangles in the same order), NULL for other extracts. */
const ins_iso *ins_iso_of(const ins_extract *ex);


#define ISO_MAX_LEVELS 64
#define CUT_MAX_PLANES 16

typedef struct iso_priv {
  const char *field;          /* isosurface: the nodal scalar */
  ins_cfg_node *field_node;
  double lev[ISO_MAX_LEVELS];
  int nlev;
  int nplanes;                /* cutplane */
  double pt[CUT_MAX_PLANES][3], nrm[CUT_MAX_PLANES][3];
  ins_iso iso;
  ins_contour ct;             /* isosurface of a quad4-only mesh: its contour lines */
  double *dist;
  int64_t dist_cap;
  /* cutplane: the kept geometry (see cut_cache_valid) */
  bool cut_cached, cut_act_set;
  uint8_t *cut_act; /* the hex activity it was cut with */
  int64_t cut_act_cap;
  int64_t cut_reused; /* runs that reused it */
} iso_priv;

typedef struct ins_ls_xyz {
  ins_context ctx;
  const ins_extract *ex;
  const ins_field *disp;
} ins_ls_xyz;

/* Node coordinates deformed as the extract asks (user: an ins_ls_xyz). */
void ins_ls_xyz_deformed(void *user, int64_t i, double p[3]);
ins_status ins_ls_priv_new(ins_context ctx, ins_extract *ex, iso_priv **p);
void ins_ls_destroy(ins_extract *ex);
/* The hex activity for the kernel: NULL when every hex is active (the same
 * output without a read of the activity per crossed hex). */
const uint8_t *ins_ls_hex_act(ins_context ctx);
/* The displacement field the extract asks for (NULL: undeformed). */
ins_status ins_ls_disp(ins_context ctx, const ins_extract *ex, ins_field **disp);
/* The kernel's output as the extract's polydata, with the chosen fields. */
ins_status ins_ls_fill(ins_context ctx, ins_extract *ex, const ins_iso *iso);
/* A name given by a type key (`field:`) must be known like the `fields:`. */
ins_status ins_ls_check_field(ins_context ctx, const ins_cfg_node *n, const char *name);
#endif
