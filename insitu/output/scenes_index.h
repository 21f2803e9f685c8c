/* output/scenes_index.h -- the scenes sidecar of the extract database
 * (insitu_scenes.json in output.dir, docs/formats.md): each scene's extracts,
 * the camera of its last key frame and its colouring, for viewers that offer
 * the config's views (insitu-view's presets). */
#ifndef INSITU_SCENES_INDEX_H
#define INSITU_SCENES_INDEX_H

#include "status.h"
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define INS_SCENES_INDEX_NAME "insitu_scenes.json"

typedef struct ins_scene_view {
  const char *name;
  int nex;
  const char *const *ex;     /* extract names */
  bool have_frame;           /* a key frame was rendered: the fields below are set */
  int64_t step;              /* of that frame */
  double time;
  double eye[3], at[3], up[3], view_angle; /* the camera it was drawn with */
  bool color;                /* coloured by a field (else material colours) */
  const char *field;
  int comp;                  /* -1 magnitude, else the component */
  const char *colormap;
  int range_mode;            /* 0 fixed, 1 running, 2 per_step */
  double lo, hi;             /* the range the frame used (the fixed one, or the resolved one) */
  bool has_cutoff;
  double cutoff;
} ins_scene_view;

/* The JSON text of the sidecar (malloc'd, NUL-terminated) into *out.  Non-finite numbers are
 * written as null. */
ins_status ins_scenes_index_text(ins_err *e, const ins_scene_view *v, int n, char **out,
                                 size_t *len);
/* Writes dir/insitu_scenes.json atomically (temporary file, fsync, rename); the bytes written
 * are added to *bytes. */
ins_status ins_scenes_index_write(ins_err *e, const char *dir, const ins_scene_view *v, int n,
                                  int64_t *bytes);

#endif
