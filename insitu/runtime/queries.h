/* runtime/queries.h -- per-step queries (reductions over the mesh), their
 * time-history CSV and plots, and the triggers evaluated over them
 * (queries.c, triggers.c; docs/config.md, "queries", "plots", "triggers"). */
#ifndef INSITU_QUERIES_H
#define INSITU_QUERIES_H

#include "context.h"
#include "expr.h"

enum { Q_MIN, Q_MAX, Q_MEAN, Q_SUM, Q_INTEGRAL, Q_COUNT_ABOVE, Q_COUNT_BELOW, Q_FAILED_COUNT,
       Q_FAILED_FRACTION, Q_PROBE, Q_NREDUCE };

typedef struct ins_query {
  char name[INS_NAME_MAX];
  int reduce;
  char field[INS_NAME_MAX];
  int material;            /* -1: every material */
  bool box;
  double lo[3], hi[3];
  double value_above;      /* count_above / count_below */
  int probe;               /* Q_PROBE: extract index */
  char signal[INS_NAME_MAX];
  ins_cfg_node *node;      /* for messages (NULL: made from a trigger expression) */
  bool broken;             /* a problem found at the commit was warned about: NaN */
  double value;            /* this step's */
  double *hist;            /* values at the evaluated steps (plots) */
} ins_query;

typedef struct ins_plot {
  char name[INS_NAME_MAX];
  int *q;                  /* query indices */
  int nq;
  long every;              /* 0: only at the end */
  char path[1024];
  char title[256];
  int width, height;
} ins_plot;

typedef struct ins_prering_entry {
  int64_t step;
  double time;
  ins_polydata pd;
  int64_t bytes;
} ins_prering_entry;

/* Pre-trigger history of one extract: its last `cap` output states. */
typedef struct ins_prering {
  ins_prering_entry *e;
  int cap, n, head;        /* oldest entry at head */
  int64_t max_bytes;
} ins_prering;

typedef struct ins_trigger {
  char name[INS_NAME_MAX];
  ins_cfg_node *when_node;
  ins_expr *when;
  int edge;                /* 0 rising, 1 falling, 2 level */
  bool prev, has_prev;
  int64_t window_steps;    /* the window: steps from the firing step ... */
  double window_time;      /* ... or a time span (<= 0: unused) */
  int64_t open_until_step; /* window open while step < this ... */
  double open_until_time;  /* ... or time <= this */
  bool open;
  int *enable_ex, n_enable_ex, *enable_sc, n_enable_sc, *snap_ex, n_snap_ex, *pre_ex, n_pre_ex;
  const char *message;
  bool eval_warned;        /* an evaluation error was warned about (once) */
  int64_t fired;
} ins_trigger;

typedef struct ins_queries {
  ins_query *q;
  int nq, qcap;
  ins_plot *p;
  int np;
  ins_trigger *t;
  int nt;
  double *values;          /* slots: step, time, then the queries */
  double *hist_t;          /* times of the evaluated steps */
  int64_t nhist, hist_cap;
  FILE *csv, *tcsv;
  int64_t csv_bytes, tcsv_bytes;
  bool prepared;
} ins_queries;

/* queries.c */
ins_status ins_queries_parse(ins_context ctx, ins_cfg_node *root);
/* At the mesh commit: check the fields and probes the queries name.  Collective
 * (every rank decides the same). */
ins_status ins_queries_prepare(ins_context ctx);
/* Evaluate every query at this step (collective), append the CSV row and
 * draw the plots due (rank 0). */
ins_status ins_queries_evaluate(ins_context ctx);
bool ins_queries_active(ins_context ctx);
/* End of the run: the plots (rank 0). */
ins_status ins_queries_finish(ins_context ctx);
void ins_queries_free(ins_context ctx);
/* The extracts were renumbered (a reload): old index j is now map[j]. */
void ins_queries_remap(ins_context ctx, const int *map);
/* The scenes were renumbered (a reload): old scene j is now map[j]. */
void ins_queries_remap_scenes(ins_context ctx, const int *map);
/* Add (or find) a query; for triggers.c. */
ins_status ins_queries_add(ins_context ctx, const ins_query *q, int *index);

/* triggers.c */
ins_status ins_triggers_parse(ins_context ctx, ins_cfg_node *root);
/* After the queries of this step: evaluate the conditions (the same on every
 * rank), fire, open and close the windows of gated extracts and scenes, write
 * pre-trigger states.  Collective. */
ins_status ins_triggers_evaluate(ins_context ctx);
/* A gated extract ran at a step outside its windows: keep its state for the
 * pre-trigger history.  Collective (the ranks agree how many states fit). */
ins_status ins_prering_push(ins_context ctx, ins_extract *ex);
/* Drop every state a pre-trigger ring holds (it stays allocated), or drop
 * them and free the ring (*r becomes NULL); NULL is allowed. */
void ins_prering_clear(ins_prering *r);
void ins_prering_free(ins_prering **r);
void ins_triggers_free(ins_context ctx);

#endif
