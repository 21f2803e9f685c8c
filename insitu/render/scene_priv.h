/* render/scene_priv.h -- the state of the scenes (render/scene.c), shared with
 * their config parser (scene_config.c) and the in-betweening (tween.c). */
#ifndef INSITU_SCENE_PRIV_H
#define INSITU_SCENE_PRIV_H
#include "field.h"
#include "worker.h"
#include "render.h"
#include "seva.h"

/* ---------------------------------------------------------------- state */

typedef struct window {
  double t0, t1;
} window;

/* A key view of a camera path (camera.keys). */
typedef struct cam_key {
  double t, pos[3], at[3], up[3], view_angle;
} cam_key;

/* An extract's own color_by inside a scene (extracts: [{extract: NAME, color_by: ...}]). */
typedef struct ex_color {
  bool set;
  char field[INS_NAME_MAX];
  int comp;
  int range_mode;      /* as scene.range_mode (whole_run: running) */
  ins_colorby cb;
  ins_ctable *table;
  bool run_valid;
  double run_lo, run_hi;
} ex_color;

typedef struct mat_cfg {
  ins_material m;
  int nhold, ninterp;
  window *hold, *interp;
} mat_cfg;

typedef struct field_copy {
  ins_field *f;
  double *v;          /* nodal: n_nodes*ncomp; element: total elements*ncomp */
  int64_t cap;
  uint8_t *present;   /* element fields: per block, has values */
  int64_t present_cap;
} field_copy;

typedef struct key_state {
  bool valid;
  int64_t step;
  double time;
  double *xyz;
  int64_t xyz_cap;
  int nf, nf_cap;
  field_copy *fc;
  ins_seva_state st;
  int64_t st_hex, st_shell, st_remote; /* sizes of the copies */
} key_state;

/* What a scene has done so far: frame numbers, counters and figures.  A
 * reload that changes a scene's settings keeps these (ins_scenes_adopt). */
typedef struct scene_run {
  int64_t frame_index;
  bool rec_reported;
  int alias_warnings;
  int64_t nonfinite_frames; /* frames that had any non-finite colour value */
  /* figures */
  int64_t frames;
  double t_prepare, t_render, t_composite, t_record;
  double t_composite_cpu; /* CPU seconds of the calling thread in the composite */
  double t_render1; /* the first frame's render (the GL context, first uploads) */
  double t_upload, t_draw, t_read; /* parts of t_render (ins_render_times) */
  double t_render_cpu;             /* process CPU time during the renders */
  /* output.async: set on the writer thread (rank 0), under its lock */
  double t_async;      /* overlay+record seconds on the writer thread */
  bool async_failed;
  ins_err async_err;
} scene_run;

typedef struct scene {
  char name[INS_NAME_MAX];
  bool gated, open;   /* switched on by a trigger's window only (ins_scenes_gate) */
  ins_cfg_node *node;
  int nex;
  int *ex;
  ex_color *exc;      /* nex entries, or NULL when no extract has its own color_by */
  int rep;
  /* colour */
  bool color;
  char field[INS_NAME_MAX];
  int comp;           /* -1: magnitude */
  int range_mode;     /* 0 fixed, 1 running, 2 per_step, 3 whole_run (insitu-render; running in situ) */
  ins_colorby cb;
  ins_ctable *table;  /* colormap given as a table (cb.table), or NULL */
  bool colorbar;
  bool run_valid;
  double run_lo, run_hi;
  bool missing_reported;
  /* camera */
  bool fit, refit, fitted;
  double pos[3], at[3], up[3], dir[3], view_angle, zoom;
  double orbit;
  bool orbit_time;
  bool origin_set;
  double orbit_t0;
  int64_t orbit_s0;
  ins_camera base;
  int nkeys;               /* camera.keys: a path of key views, interpolated in time */
  cam_key *keys;
  ins_camera last_cam;     /* the camera of the last frame (tests, reports) */
  /* the last key frame's view, for the scenes index (output/scenes_index.h) */
  bool have_view;
  ins_camera view_cam;
  double view_lo, view_hi, view_time;
  int64_t view_step;
  int nlights;
  ins_light lights[INS_MAX_LIGHTS];
  int nmat;
  mat_cfg *mats;
  ins_material *mat_flat;
  /* image */
  int width, height;
  float bg[4], fg[3];
  const char *font_path;
  long font_size;
  const char *title;
  bool annotate;
  /* cadence and recorders */
  long every, inbetween;
  int nrec;
  ins_recorder *rec;
  /* aliasing */
  bool alias;
  double freq, min_samples;
  const char *freq_src;
  double last_dt;
  int64_t nonfinite_last;  /* non-finite colour values in the last frame (max over ranks) */
  char alias_msg[1024];
  /* in-betweening */
  key_state prev;
  ins_polydata *rprev;     /* insitu-render: the previous key's geometry per extract */
  bool rprev_valid;
  int64_t rprev_step;
  double rprev_time;
  uint8_t *node_mat_held;  /* scratch: node held in this frame */
  int64_t held_cap;
  /* per frame scratch */
  ins_polydata *scratch;   /* nex polydatas for in-between runs */
  ins_drawable *draw;
  uint8_t **colors;
  int64_t *colors_cap;
  ins_image img;
  float *zbuf;
  int64_t zbuf_cap;
  ins_font *font;
  /* output.async: finished frames go to the writer thread (rank 0), which
   * draws the overlays and runs the recorders; fields below under its lock */
  struct fjob *fpool;
  scene_run run;
} scene;

/* A finished frame handed to the writer thread. */
typedef struct fjob {
  ins_job base;
  ins_context ctx;
  scene *s;
  struct fjob *next_free;
  ins_image img;       /* copy of the composited frame */
  float *zbuf;
  int64_t zbuf_cap;
  ins_camera cam;
  ins_colorby cb;
  bool has_cb;
  char ann[160];
  int64_t index, step;
  double time;
  bool key;
  int64_t bytes_out;
} fjob;

struct ins_scenes {
  int n;
  scene *s;
  ins_renderer *r;
  struct ins_worker *writer; /* the context's, when output.async (rank 0 uses it) */
  int64_t async_bytes;       /* frame bytes written by the writer (its lock) */
  ins_user_rec *users;       /* recorder types registered by the solver */
  bool started;              /* the first ins_scenes_execute ran (recorder types checked) */
};


/* scene.c: material colours by material id modulo 8. */
extern const float ins_scene_palette[8][3];
/* scene.c: the scalar scene s colours by, of tuple i of a (a component or the magnitude). */
double ins_scene_scalar(const scene *s, const ins_array *a, int64_t i);
/* scene.c: render and queue one frame of scene s (tween: from the in-between state). */
ins_status ins_scene_render_frame(ins_context ctx, scene *s, bool tween, int64_t key_step, double frac_step, double t);
/* tween.c: keep the key state of a scene; re-run its extracts on the
 * installed state; render its in-between frames before the key frame. */
ins_status ins_tween_capture(ins_context ctx, scene *s);
ins_status ins_tween_run_extracts(ins_context ctx, scene *s, bool tween);
ins_status ins_tween_frames(ins_context ctx, scene *s);
#endif
