/*
 * render.h -- private interfaces of the picture path: colour maps, text,
 * the OSMesa renderer, sort-last compositing, recorder drivers and scenes.
 *
 *   scene.c ─► colormap.c (Eq. 16) ─► osmesa.c (one rank's primitives
 *   with depth) ─► composite.c (binary swap over MPI) ─► text.c (colour bar,
 *   annotation, rank 0) ─► recorders/recorder.c ─► recorders/{exr,png,video}.c
 *
 * Everything here except composite.c and scene.c is a kernel: no MPI, no
 * global state.  Images are stored top row first.
 */
#ifndef INSITU_RENDER_H
#define INSITU_RENDER_H

#include "config.h"
#include "polydata.h"

/* ---------------------------------------------------------------- images */
/* An RGBA8 colour image with a depth value per pixel.  Depth is the window
 * depth of OpenGL in [0,1] (1 = background) while rendering and compositing;
 * recorders receive eye-space distances instead (see ins_frame). */
typedef struct ins_image {
  int w, h;
  uint8_t *rgba;   /* w*h*4, row 0 at the top */
  float *depth;    /* w*h */
  int64_t cap;     /* pixels allocated */
  /* compositing scratch (a message out and one in), kept between frames */
  uint8_t *xbuf;
  int64_t xcap; /* bytes */
} ins_image;

/* (Re)size an image, keeping its memory when it is large enough. */
ins_status ins_image_resize(ins_err *e, ins_image *img, int w, int h);
/* Fill with a background colour (components 0..1) and depth 1. */
void ins_image_clear(ins_image *img, const float bg[4]);
void ins_image_free(ins_image *img);

/* ---------------------------------------------------------------- colour maps */
typedef enum ins_cmap_id {
  INS_CMAP_VIRIDIS = 0,   /* perceptually uniform, dark blue -> yellow */
  INS_CMAP_PLASMA,        /* perceptually uniform, indigo -> yellow */
  INS_CMAP_COOL_WARM,     /* Moreland's diverging blue -> white -> red */
  INS_CMAP_ZERO_EMPHASIS, /* diverging with a dark band where the value is 0 */
  INS_CMAP_RAINBOW,       /* blue -> cyan -> green -> yellow -> red */
  INS_CMAP_GRAY,          /* black -> white */
  INS_CMAP_COUNT
} ins_cmap_id;
/* Config words of the maps above, in order, NULL-terminated. */
extern const char *const ins_cmap_names[];

/* A colour table of the user's: control points x (increasing; the first is
 * phi = 0, the last phi = 1) with colours, interpolated linearly in RGB. */
#define INS_CTABLE_MAX 1024
typedef struct ins_ctable {
  int n;
  double x[INS_CTABLE_MAX];
  float rgb[INS_CTABLE_MAX][3];
} ins_ctable;
/* Colour of table t at phi in [0,1]. */
void ins_ctable_eval(const ins_ctable *t, double phi, float rgb[3]);

/* How a scalar becomes a colour. */
typedef struct ins_colorby {
  int cmap;            /* ins_cmap_id (unused when table is set) */
  const ins_ctable *table; /* a user colour table, or NULL */
  double lo, hi;       /* theta_min, theta_max of Eq. 16 */
  bool has_cutoff;     /* values below cutoff get `neutral` */
  double cutoff;
  float neutral[3];    /* 0..1 */
  float nan_rgb[3];    /* colour of NaN and +-Inf values */
} ins_colorby;

/* Eq. 16: phi = (theta - theta_min) / (theta_max - theta_min), clamped to
 * [0,1]; a degenerate range maps everything to 0.5. */
double ins_cmap_phi(double theta, double lo, double hi);
/* Colour of map `cmap` at phi in [0,1]; `zero_phi` is where the value 0 falls
 * (used by the zero-emphasis map, ignored by the others; pass 0.5 otherwise). */
void ins_cmap_eval(int cmap, double phi, double zero_phi, float rgb[3]);
/* Full mapping of one value: NaN colour, cutoff, then Eq. 16 and the map. */
void ins_colorby_map(const ins_colorby *cb, double theta, uint8_t rgba[4]);

/* ---------------------------------------------------------------- text */
/* A font: FreeType with a TrueType file when built with FreeType and the file
 * opens, else an embedded bitmap font scaled to the requested size. */
typedef struct ins_font ins_font;
/* path NULL: DejaVu Sans from fonts-dejavu-core, falling back to the embedded
 * font; "builtin": the embedded font.  px: pixel height of the em square. */
ins_status ins_font_open(ins_err *e, const char *path, int px, ins_font **font);
void ins_font_close(ins_font **font);
bool ins_font_is_freetype(const ins_font *font);
/* Line metrics in pixels. */
int ins_font_ascent(const ins_font *font);
int ins_font_line_height(const ins_font *font);
/* Advance width of a string (ASCII; other bytes draw as '?'). */
int ins_text_width(ins_font *font, const char *s);
/* Draw s with its baseline at row y, starting at column x, alpha-blended in
 * colour rgb (0..255).  Clipped to the image. */
ins_status ins_text_draw(ins_err *e, ins_font *font, ins_image *img, int x, int y, const char *s,
                         const uint8_t rgb[3]);

/* Overlays drawn on rank 0 after compositing. */
typedef struct ins_overlay {
  const ins_colorby *cb;   /* colour bar, or NULL */
  const char *bar_title;   /* field name over the bar */
  const char *annotation;  /* e.g. "t = 1.2e-03   step 40", or NULL */
  const char *title;       /* scene title, or NULL */
  float fg[3];             /* text colour 0..1 */
} ins_overlay;
/* Colour bar along the right edge (labelled ticks at round values: 1, 2 or 5
 * times a power of ten, about five of them) and text in the upper-left corner. */
ins_status ins_overlay_draw(ins_err *e, ins_font *font, ins_image *img, const ins_overlay *ov);

/* ---------------------------------------------------------------- rendering */
typedef enum ins_rep {
  INS_REP_SOLID = 0,
  INS_REP_WIREFRAME,
  INS_REP_SOLID_EDGES,
  INS_REP_POINTS
} ins_rep;
extern const char *const ins_rep_names[];

typedef struct ins_camera {
  double eye[3], at[3], up[3];
  double view_angle;   /* vertical, degrees */
  double znear, zfar;  /* > 0 */
} ins_camera;

#define INS_MAX_LIGHTS 8
typedef struct ins_light {
  double pos[3];       /* world coordinates (a point), or a direction if directional */
  float rgb[3];
  bool directional;
  bool headlight;      /* at the eye, pointing at look_at (pos ignored) */
} ins_light;

typedef struct ins_material {
  int id;              /* material number (cell array "material") */
  float rgb[3];        /* colour when the scene is not coloured by a field */
  float diffuse, specular, shininess, opacity;
} ins_material;

/* One polydata to draw, with its colours already mapped: either one RGBA per
 * point or one per cell (VTK cell order: verts, lines, polys). */
typedef struct ins_drawable {
  const ins_polydata *pd;
  const uint8_t *point_rgba;
  const uint8_t *cell_rgba;
  int rep;             /* ins_rep */
  /* Identity of the drawable from frame to frame (e.g. the scene's slot for
   * one of its extracts), or NULL.  With a key the renderer keeps the GL-side
   * buffers of what it drew and, at the next frame with the same key, draws
   * them again when the geometry is the same bytes (uploading the colours
   * alone when only they changed).  Keys must be unique within a frame. */
  const void *key;
} ins_drawable;

typedef struct ins_render_scene {
  int width, height;
  float bg[4];
  ins_camera cam;
  int nlights;
  ins_light lights[INS_MAX_LIGHTS];
  int nmat;
  const ins_material *mat;    /* looked up by id; others use dflt */
  ins_material dflt;
  float edge_rgb[3];
  float line_width, point_size;
  int ndraw;
  const ins_drawable *draw;
} ins_render_scene;

/* Camera framing the sphere (center, radius): the eye sits along `dir` (from
 * look_at towards the eye) far enough for the sphere to fit the view angle. */
void ins_camera_fit(ins_camera *cam, const double center[3], double radius, const double dir[3],
                    const double up[3], double view_angle, double aspect);
/* Near/far planes enclosing the box lo..hi as seen from cam->eye. */
void ins_camera_clip(ins_camera *cam, const double lo[3], const double hi[3]);
/* Rotate eye about the up axis through look_at by `deg` degrees. */
void ins_camera_orbit(ins_camera *cam, double deg);
/* Eye-space distance of window depth d (1 -> INFINITY). */
float ins_depth_to_distance(const ins_camera *cam, float d);

typedef struct ins_renderer ins_renderer;
/* False when the library was built without OSMesa (rendering then returns
 * INS_ERR_UNSUPPORTED). */
bool ins_render_available(void);
ins_status ins_renderer_create(ins_err *e, ins_renderer **r);
void ins_renderer_destroy(ins_renderer **r);
/* Draw the scene into out (resized to the scene's size): colour and window
 * depth, top row first.  Not thread-safe per renderer. */
ins_status ins_render(ins_err *e, ins_renderer *r, const ins_render_scene *sc, ins_image *out);
/* Where the last ins_render's time went (seconds). */
typedef struct ins_render_times {
  double upload;  /* comparing the drawables with the kept copies, gathering, uploading */
  double draw;    /* GL state, draw calls and glFinish (llvmpipe's vertex and pixel work) */
  double read;    /* the depth read back */
  double total;
  double cpu;     /* CPU seconds of the process meanwhile (all its threads) */
} ins_render_times;
void ins_renderer_times(const ins_renderer *r, ins_render_times *t);

/* ---------------------------------------------------------------- compositing */
/* Kernel: per pixel keep the nearer of dst and src (depth test).  On equal
 * depth src wins only when src_first (it comes from lower ranks). */
void ins_composite_span(uint8_t *dst_rgba, float *dst_z, const uint8_t *src_rgba,
                        const float *src_z, int64_t n, bool src_first);
/* Sort-last depth compositing of every rank's img into the finished image on
 * rank 0 of comm: fold ranks beyond the largest power of two, binary swap
 * (each stage exchanges half of the current pixel range with the partner), then
 * gather the 1/P pieces to rank 0.  Collective; every rank must pass an image
 * of the same size (a rank with nothing to draw passes a cleared image).
 * On ranks other than 0 img is scratch afterwards. */
ins_status ins_composite(ins_err *e, MPI_Comm comm, ins_image *img);

/* ---------------------------------------------------------------- recorders */
/* A finished frame as a recorder driver receives it (rank 0 only): the public
 * ins_frame of insitu.h, which recorders registered with ins_recorder_register
 * receive too.  depth is NULL when no recorder of the scene uses it. */

typedef struct ins_recorder ins_recorder;

/* A recorder type registered with ins_recorder_register (insitu.h): the
 * solver's callbacks, called through ins_rec_user_driver. */
typedef struct ins_user_rec {
  char name[64];
  ins_recorder_ops ops;
  void *user;
  struct ins_user_rec *next;
} ins_user_rec;

/* A recorder driver.  To add one, fill this table in a new rec_NAME.c and list
 * it in ins_recorder_types (recorder.c).  All callbacks run on rank 0 only, get
 * an error record to fill, and must not abort.
 *  parse: read the driver's own config keys from the recorder map (the
 *         common keys type/path/fps/every/inbetween are read already); may be NULL.
 *  open:  called before the first frame, with r->path, r->width, r->height and
 *         r->fps set; allocate r->priv.
 *  frame: consume one frame (copy what you keep; the buffers are reused).
 *  close: flush and finish the output; free r->priv.  Called once, also after
 *         a failed open or frame.  */
typedef struct ins_rec_driver {
  const char *type;
  const char *default_path;   /* relative to output.dir, "%s" = scene name */
  ins_status (*parse)(ins_err *e, const ins_cfg *cfg, ins_cfg_node *node, ins_recorder *r);
  ins_status (*open)(ins_err *e, ins_recorder *r);
  ins_status (*frame)(ins_err *e, ins_recorder *r, const ins_frame *f);
  ins_status (*close)(ins_err *e, ins_recorder *r);
  /* Image sequences (one file per frame): after a frame fails with INS_ERR_IO
   * or INS_ERR_NOMEM (disk full, quota, memory pressure) the recorder is
   * suspended instead of switched off: later frames are tried, dropped
   * silently while they fail, and recording resumes with the first frame that
   * is written.  Drivers whose output is one stream (video) leave it false. */
  bool resumable;
  /* Set (to what the build lacks, e.g. "the library was built without libpng
   * (libpng-dev)") for a built-in type compiled out: the type still parses,
   * and opening it fails with INS_ERR_UNSUPPORTED and this text. */
  const char *missing;
} ins_rec_driver;

struct ins_recorder {
  const ins_rec_driver *ops;
  char path[1024];      /* file (video) or pattern with one %d / %0Nd (image sequences) */
  int width, height;
  double fps;
  /* driver options */
  char codec[32];       /* video: libx264 (default), mpeg4, ... */
  char preset[32];      /* video: x264 preset */
  int crf;              /* video: x264 constant rate factor */
  int64_t bitrate;      /* video: bits/s for codecs without crf */
  bool depth;           /* exr: write the "Z" channel */
  bool half;            /* exr: RGBA as half (else float) */
  int compression;      /* exr: exr_compression_t */
  void *priv;
  /* state kept by recorder.c */
  bool opened, failed, closed;
  bool suspended;       /* resumable driver: the last frame failed, waiting for room */
  int64_t frames;       /* frames accepted */
  int64_t dropped;      /* frames lost while suspended (the failing one included) */
  int64_t suspensions;  /* times suspended (each reported once) */
  int64_t bytes;        /* bytes written (drivers add to it) */
  double seconds;       /* time spent in frame() (including open) */
  double write_seconds; /* time spent writing the file (video: muxing and writing
                           packets, on the encoder thread) */
  double background_seconds; /* time a driver's own thread worked for it, off the
                                caller's path (video: conversion, encoding, writing) */
  /* registered recorders (ins_rec_user_driver) */
  char type[64];        /* the config's type word */
  const char *scene;    /* the scene's name (owned by the scene) */
  ins_cfg_node *node;   /* the recorder's config map (its other keys are the options) */
  const ins_user_rec *user; /* NULL until registered */
  bool unresolved;      /* the type is neither built in nor registered (yet) */
  char unresolved_msg[1024]; /* the config error to report if it stays so */
  char used_codec[32];  /* video: codec actually used */
  char warning[1280];   /* driver note for the log (e.g. codec fallback) */
};

/* All drivers (NULL-terminated): null, png, exr, video. */
extern const ins_rec_driver *const ins_recorder_types[];
extern const ins_rec_driver ins_rec_null_ops, ins_rec_png_ops, ins_rec_exr_ops,
    ins_rec_video_ops;
/* The driver of every registered recorder type: it calls the solver's
 * ins_recorder_ops (r->user) with the same ins_frame the built-ins get. */
extern const ins_rec_driver ins_rec_user_driver;
/* A built-in driver by its config word, or NULL. */
const ins_rec_driver *ins_recorder_find(const char *type);
/* Does recorder r want ins_frame.depth (exr with depth, registered ones that ask)? */
bool ins_recorder_uses_depth(const ins_recorder *r);
/* Set the common fields to their defaults for driver ops. */
void ins_recorder_init(ins_recorder *r, const ins_rec_driver *ops);
/* Deliver a frame: opens on the first call; after a failure the recorder is
 * switched off and later frames are dropped silently (the failure is reported
 * once, by the call that failed) -- except for a resumable driver's I/O or
 * memory failure, which suspends it until a frame is written again (reported
 * once per suspension; see ins_rec_driver.resumable). */
ins_status ins_recorder_frame(ins_err *e, ins_recorder *r, const ins_frame *f);
/* Close if opened (idempotent). */
ins_status ins_recorder_close(ins_err *e, ins_recorder *r);
/* The file name of frame `index` for a pattern with one %d or %0Nd. */
ins_status ins_recorder_frame_path(ins_err *e, const char *pattern, int64_t index, char *out,
                                   size_t len);
/* True when pattern has exactly one %d / %0Nd and no other '%'. */
bool ins_recorder_pattern_ok(const char *pattern);
/* Make the directory that will hold path. */
ins_status ins_recorder_mkdir_for(ins_err *e, const char *path);

/* ---------------------------------------------------------------- plots */
/* A time-history plot (plot.c): one line per series over a shared x axis,
 * axes with round ticks, labels in `font`, a legend.  Kernel, rank 0. */
typedef struct ins_plot_series {
  const char *name;
  const double *x, *y;   /* n points (NaN y: a gap) */
  int64_t n;
} ins_plot_series;
ins_status ins_plot_draw(ins_err *e, ins_font *font, ins_image *img, const char *title,
                         const char *xlabel, const ins_plot_series *s, int ns);
/* Write an image as an RGB PNG, atomically (recorders/png.c). */
ins_status ins_png_write(ins_err *e, const char *path, const ins_image *img, int64_t *bytes);

/* ---------------------------------------------------------------- animation kernels */
/* out[i] = a[i] + s * (b[i] - a[i]); exact at s = 0 and s = 1. */
void ins_lerp(double *out, const double *a, const double *b, int64_t n, double s);


/* ---------------------------------------------------------------- scenes */
/* Hooks for context.c.  Scenes are parsed after the extracts (they refer to
 * them by name) from the top-level `scenes:` map of the config. */
typedef struct ins_scenes ins_scenes;
ins_status ins_scenes_parse(ins_context ctx, ins_cfg_node *root);
/* Render the scenes due at ctx->step (after the extracts ran) and the
 * in-between frames before them.  Collective. */
ins_status ins_scenes_execute(ins_context ctx);
/* Is any scene due at ctx->step?  Local. */
bool ins_scenes_due(ins_context ctx);
/* The same for a given step, from the cadences only (no state: callable
 * while an overlapped step runs). */
bool ins_scenes_due_at(ins_context ctx, int64_t step);
/* ins_recorder_register (insitu.h): add a recorder type; the scenes'
 * recorders of that type use it.  Local. */
ins_status ins_scenes_register_recorder(ins_context ctx, const char *name,
                                        const ins_recorder_ops *ops, void *user);
/* Scene named `name` (index) or -1.  Local. */
int ins_scenes_find(ins_context ctx, const char *name);
/* A scene switched on by triggers: while gated it renders only when open
 * (the same on every rank: triggers agree).  Local. */
void ins_scenes_gate(ins_context ctx, int i, bool gated, bool open);
/* A reload (runtime/reload.c) with ctx->scenes freshly parsed from the new
 * config and `old` the running scenes.  reload_check: a scene that keeps its
 * name but changes may not change its image size or recorders (they go on in
 * the same files); a new scene's registered recorder types are resolved.
 * adopt: an unchanged scene stays as it was (state, recorders, in-between
 * state); a changed one takes the new settings and the old recorders, frame
 * numbers and counters (its in-between state starts again); a removed one
 * has its recorders closed (a movie is complete).  `old` is freed;
 * exmap[old extract] = new extract, scmap[old scene] = new scene or -1.
 * Writer drained first.  Local (the recorders' closes on rank 0). */
int ins_scenes_count(const ins_scenes *sc);
ins_status ins_scenes_reload_check(ins_context ctx, const ins_scenes *old);
ins_status ins_scenes_adopt(ins_context ctx, ins_scenes *old, const int *exmap, int *scmap);
/* Close the recorders (finishes the videos).  Collective. */
ins_status ins_scenes_finish(ins_context ctx);
void ins_scenes_free(ins_context ctx);
/* For tests and reports: aliasing warnings issued by scene i so far (and the
 * last message), frames rendered by scene i; -1 if there is no such scene. */
int ins_scenes_alias_warnings(ins_context ctx, int scene_index, const char **msg);
int64_t ins_scenes_frames(ins_context ctx, int scene_index);
/* Non-finite (NaN, +-Inf) colour values scene i met in its last frame (the
 * largest count of any rank; also warned about), and in *frames how many of
 * its frames had any; -1 if there is no such scene. */
int64_t ins_scenes_nonfinite(ins_context ctx, int scene_index, int64_t *frames);
/* Per-frame cost of scene i, summed over its frames so far (for benchmarks
 * and reports).  Returns false if there is no such scene. */
typedef struct ins_scene_times {
  int64_t frames;
  double prepare;     /* colours, bounds and camera (with their MPI agreement) */
  double render;      /* this rank's OSMesa rendering and readback */
  double render_upload, render_draw, render_read; /* its parts (ins_render_times) */
  double render_cpu;  /* CPU seconds of the process during the render (all threads) */
  double composite;   /* depth compositing over MPI */
  double composite_cpu; /* its CPU seconds on the calling thread (a blocking MPI wait
                           * polls, and counts here) */
  double record;      /* rank 0: overlays, depth conversion and the recorders */
  double rec_seconds; /* rank 0: in the recorders (part of record) */
  double rec_write;   /* rank 0: writing files (drivers that tell; may be on their thread) */
  double rec_background; /* rank 0: recorders' own threads (video encoding), off the path */
  int64_t rec_bytes;
} ins_scene_times;
bool ins_scenes_times(ins_context ctx, int scene_index, ins_scene_times *out);
/* Frame bytes written by the asynchronous writer so far (waits for it). */
int64_t ins_scenes_async_bytes(ins_context ctx);
/* The camera of scene i's last frame (false: no such scene). */
bool ins_scenes_last_camera(ins_context ctx, int scene_index, ins_camera *cam);
/* The geometry of the scene's j-th extract in the last in-between frame. */
const ins_polydata *ins_scenes_tween_pd(ins_context ctx, int scene_index, int j);

#endif
