/*
 * triggers.c -- conditions over the queries, the step and the time, and what
 * they switch: windows of gated extracts and scenes, one-shot snapshots,
 * messages, and the pre-trigger history (an oscilloscope's pre-trigger: the
 * last K states of an extract kept in memory and written when it fires).
 *
 * Every rank evaluates every condition on the same doubles (queries.c
 * broadcasts rank 0's results), so the ranks never disagree about a trigger
 * and the collective writes that follow are reached by all of them.
 */
#include "alloc.h"
#include "io.h"
#include "queries.h"
#include "render.h"
#include "vtk.h"
#include <errno.h>
#include <math.h>

static const char *const EDGE_WORDS[] = {"rising", "falling", "level", NULL};

/* Calls a condition may use to make a query of its own over the whole mesh. */
static const char *const CALL_REDUCE[] = {"min", "max", "mean", "sum", "integral",
                                          "count_above", "count_below", NULL};
static const int CALL_Q[] = {Q_MIN, Q_MAX, Q_MEAN, Q_SUM, Q_INTEGRAL, Q_COUNT_ABOVE, Q_COUNT_BELOW};

typedef struct binder {
  ins_context ctx;
  ins_cfg_node *node;
} binder;

static ins_status bind(void *user, ins_expr *x) {
  binder *b = user;
  ins_context ctx = b->ctx;
  ins_queries *Q = ctx->queries;
  if (x->kind == INS_EX_NAME) {
    if (!strcmp(x->name, "step")) x->slot = 0;
    else if (!strcmp(x->name, "time")) x->slot = 1;
    for (int i = 0; i < Q->nq && x->slot < 0; i++)
      if (!strcmp(Q->q[i].name, x->name)) x->slot = 2 + i;
    if (x->slot < 0 && (!strcmp(x->name, "failed_count") || !strcmp(x->name, "failed_fraction"))) {
      ins_query q = {0};
      snprintf(q.name, sizeof q.name, "%s", x->name);
      q.reduce = x->name[7] == 'c' ? Q_FAILED_COUNT : Q_FAILED_FRACTION;
      q.material = -1;
      q.probe = -1;
      int idx;
      INS_TRY(ins_queries_add(ctx, &q, &idx));
      x->slot = 2 + idx;
    }
    if (x->slot < 0)
      return ins_cfg_error_col(&ctx->err, &ctx->cfg, b->node, x->offset,
                               "unknown name '%s' (a query, step, time, failed_count or "
                               "failed_fraction)",
                               x->name);
    return INS_OK;
  }
  int r = -1;
  for (int k = 0; CALL_REDUCE[k]; k++)
    if (!strcmp(CALL_REDUCE[k], x->name)) r = k;
  if (r < 0)
    return ins_cfg_error_col(&ctx->err, &ctx->cfg, b->node, x->offset,
                             "unknown function '%s' (min, max, mean, sum, integral, count_above, "
                             "count_below, delta, rising, falling, abs)",
                             x->name);
  bool count = CALL_Q[r] == Q_COUNT_ABOVE || CALL_Q[r] == Q_COUNT_BELOW;
  if (x->nargs != (count ? 2 : 1) || x->arg[0]->kind != INS_EX_NAME ||
      (count && x->arg[1]->kind != INS_EX_NUM &&
       !(x->arg[1]->kind == INS_EX_UNARY && x->arg[1]->arg[0]->kind == INS_EX_NUM)))
    return ins_cfg_error_col(&ctx->err, &ctx->cfg, b->node, x->offset,
                             count ? "%s takes a field name and a number: %s(field, value)"
                                   : "%s takes one field name: %s(field)",
                             x->name, x->name);
  ins_query q = {0};
  q.reduce = CALL_Q[r];
  q.material = -1;
  q.probe = -1;
  snprintf(q.field, sizeof q.field, "%s", x->arg[0]->name);
  char name[200];
  if (count) {
    q.value_above = x->arg[1]->kind == INS_EX_NUM ? x->arg[1]->num : -x->arg[1]->arg[0]->num;
    snprintf(name, sizeof name, "%s(%s,%.9g)", x->name, q.field, q.value_above);
  } else {
    snprintf(name, sizeof name, "%s(%s)", x->name, q.field);
  }
  if (strlen(name) >= sizeof q.name)
    return ins_cfg_error_col(&ctx->err, &ctx->cfg, b->node, x->offset, "%s: name too long",
                             x->name);
  memcpy(q.name, name, strlen(name) + 1);
  int idx;
  INS_TRY(ins_queries_add(ctx, &q, &idx));
  x->slot = 2 + idx;
  return INS_OK;
}

/* A list of extract or scene names.  kinds: 1 extracts, 2 scenes, 3 either. */
static ins_status name_list(ins_context ctx, ins_cfg_node *map, const char *key, int kinds,
                            int **ex, int *nex, int **sc, int *nsc) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  const char **names = NULL;
  int n = 0;
  INS_TRY(ins_cfg_strings(e, cfg, map, key, &names, &n));
  ins_cfg_node *ln = ins_cfg_get(map, key);
  *ex = ins_calloc((size_t)n + 1, sizeof **ex);
  if (sc) *sc = ins_calloc((size_t)n + 1, sizeof **sc);
  if (!*ex || (sc && !*sc)) {
    ins_free(names);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory for a trigger");
  }
  for (int i = 0; i < n; i++) {
    ins_cfg_node *item = ln->kind == INS_CFG_SEQ ? ln->child[i] : ln;
    int found = -1;
    for (int k = 0; k < ctx->n_extracts && (kinds & 1); k++)
      if (!strcmp(ctx->extracts[k].name, names[i])) found = k;
    if (found >= 0) {
      if (!ctx->extracts[found].ops->writes_vtk) {
        ins_free(names);
        return ins_cfg_error(e, cfg, item,
                             "extract '%s' (%s) writes at its own cadence and cannot be switched "
                             "by a trigger",
                             ctx->extracts[found].name, ctx->extracts[found].ops->type);
      }
      (*ex)[(*nex)++] = found;
      continue;
    }
    int s = (kinds & 2) ? ins_scenes_find(ctx, names[i]) : -1;
    if (s >= 0) {
      (*sc)[(*nsc)++] = s;
      continue;
    }
    ins_status st = ins_cfg_error(e, cfg, item, "no %s named '%s'",
                                  kinds == 3 ? "extract or scene" : "extract", names[i]);
    ins_free(names);
    return st;
  }
  ins_free(names);
  return INS_OK;
}

static ins_status parse_trigger(ins_context ctx, ins_cfg_node *n, ins_trigger *t) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (n->kind != INS_CFG_MAP)
    return ins_cfg_error(e, cfg, n, "expected a map (when:, window:, enable:, snapshot:, message:, "
                                    "pre_trigger:)");
  snprintf(t->name, sizeof t->name, "%.*s", INS_NAME_MAX - 1, n->key);
  ins_cfg_node *w = ins_cfg_get(n, "when");
  if (!w || w->kind != INS_CFG_SCALAR)
    return ins_cfg_error(e, cfg, w ? w : n, "a trigger needs 'when: CONDITION' (e.g. max(plastic_strain) > 0.3)");
  t->when_node = w;
  int at = 0;
  ins_err pe = {0};
  if (ins_expr_parse(&pe, w->value, &t->when, &at) != INS_OK)
    return ins_cfg_error_col(e, cfg, w, at, "%s", pe.msg);
  binder b = {ctx, w};
  INS_TRY(ins_expr_walk(t->when, bind, &b));
  INS_TRY(ins_cfg_enum(e, cfg, n, "edge", EDGE_WORDS, 0, &t->edge));
  ins_cfg_node *win = ins_cfg_get(n, "window");
  t->window_steps = 1;
  t->window_time = 0;
  if (win) {
    if (win->kind != INS_CFG_MAP || (!ins_cfg_get(win, "steps") == !ins_cfg_get(win, "time")))
      return ins_cfg_error(e, cfg, win, "expected {steps: N} or {time: T}");
    long ns = 0;
    INS_TRY(ins_cfg_int(e, cfg, win, "steps", 0, 1, 1000000000, &ns));
    INS_TRY(ins_cfg_double(e, cfg, win, "time", 0, 0, 1e300, &t->window_time));
    if (ns > 0) t->window_steps = ns, t->window_time = 0;
    else t->window_steps = 0;
  }
  INS_TRY(name_list(ctx, n, "enable", 3, &t->enable_ex, &t->n_enable_ex, &t->enable_sc,
                    &t->n_enable_sc));
  INS_TRY(name_list(ctx, n, "snapshot", 1, &t->snap_ex, &t->n_snap_ex, NULL, NULL));
  INS_TRY(ins_cfg_string(e, cfg, n, "message", NULL, &t->message));
  ins_cfg_node *pre = ins_cfg_get(n, "pre_trigger");
  if (pre) {
    if (pre->kind != INS_CFG_MAP)
      return ins_cfg_error(e, cfg, pre, "expected {extracts: [...], states: K, max_mb: M}");
    INS_TRY(name_list(ctx, pre, "extracts", 1, &t->pre_ex, &t->n_pre_ex, NULL, NULL));
    if (t->n_pre_ex == 0) return ins_cfg_error(e, cfg, pre, "pre_trigger needs 'extracts'");
    long k = 0;
    double mb = 0;
    INS_TRY(ins_cfg_int(e, cfg, pre, "states", 5, 1, 10000, &k));
    INS_TRY(ins_cfg_double(e, cfg, pre, "max_mb", 64, 0.001, 65536, &mb));
    for (int i = 0; i < t->n_pre_ex; i++) {
      ins_extract *ex = &ctx->extracts[t->pre_ex[i]];
      if (ex->pre)
        return ins_cfg_error(e, cfg, pre, "extract '%s' already has a pre-trigger history",
                             ex->name);
      ex->pre = ins_calloc(1, sizeof *ex->pre);
      INS_CHECK(e, ex->pre, INS_ERR_NOMEM, "out of memory for a pre-trigger history");
      ex->pre->e = ins_calloc((size_t)k, sizeof *ex->pre->e);
      INS_CHECK(e, ex->pre->e, INS_ERR_NOMEM, "out of memory for a pre-trigger history");
      ex->pre->cap = (int)k;
      ex->pre->max_bytes = (int64_t)(mb * 1048576.0);
      ex->gated = true; /* kept in memory until the trigger fires */
    }
  }
  if (t->n_enable_ex + t->n_enable_sc + t->n_snap_ex + t->n_pre_ex == 0 && !t->message)
    return ins_cfg_error(e, cfg, n,
                         "a trigger needs an action: enable, snapshot, message or pre_trigger");
  for (int i = 0; i < t->n_enable_ex; i++) ctx->extracts[t->enable_ex[i]].gated = true;
  for (int i = 0; i < t->n_enable_sc; i++) ins_scenes_gate(ctx, t->enable_sc[i], true, false);
  return INS_OK;
}

ins_status ins_triggers_parse(ins_context ctx, ins_cfg_node *root) {
  ins_queries *Q = ctx->queries;
  ins_cfg_node *ts = ins_cfg_get(root, "triggers");
  if (!ts) return INS_OK;
  if (ts->kind != INS_CFG_MAP)
    return ins_cfg_error(&ctx->err, &ctx->cfg, ts, "expected a map of trigger name -> trigger");
  Q->t = ins_calloc((size_t)(ts->n ? ts->n : 1), sizeof *Q->t);
  INS_CHECK(&ctx->err, Q->t, INS_ERR_NOMEM, "out of memory for the triggers");
  for (int i = 0; i < ts->n; i++) {
    Q->nt = i + 1;
    INS_TRY(parse_trigger(ctx, ts->child[i], &Q->t[i]));
  }
  return INS_OK;
}

/* ---------------------------------------------------------------- pre-trigger ring */

static int64_t pd_bytes(const ins_polydata *pd) {
  int64_t b = pd->pts_cap * (int64_t)sizeof(double) +
              (pd->vert_cap + pd->line_off_cap + pd->line_conn_cap + pd->poly_off_cap +
               pd->poly_conn_cap) * (int64_t)sizeof(int64_t);
  for (int i = 0; i < pd->npa; i++) b += pd->pa[i].cap;
  for (int i = 0; i < pd->nca; i++) b += pd->ca[i].cap;
  return b;
}

static void ring_drop_oldest(ins_prering *r) {
  ins_pd_free(&r->e[r->head].pd);
  r->head = (r->head + 1) % r->cap;
  r->n--;
}

void ins_prering_clear(ins_prering *r) {
  while (r && r->n > 0) ring_drop_oldest(r);
}

void ins_prering_free(ins_prering **r) {
  if (!*r) return;
  ins_prering_clear(*r);
  ins_free((*r)->e);
  ins_free(*r);
  *r = NULL;
}

ins_status ins_prering_push(ins_context ctx, ins_extract *ex) {
  ins_prering *r = ex->pre;
  ins_err *e = &ctx->err;
  if (r->n == r->cap) ring_drop_oldest(r);
  ins_prering_entry *en = &r->e[(r->head + r->n) % r->cap];
  memset(en, 0, sizeof *en);
  ins_status st = ins_pd_copy(e, &en->pd, &ex->pd);
  en->step = ctx->step;
  en->time = ctx->time;
  en->bytes = pd_bytes(&en->pd);
  if (st == INS_OK) r->n++;
  else ins_pd_free(&en->pd);
  /* How many of the newest states fit the budget here; the ranks keep the
   * smallest count, so they write the same steps when the trigger fires. */
  int keep = 0;
  int64_t sum = 0;
  for (int i = r->n - 1; i >= 0; i--) {
    sum += r->e[(r->head + i) % r->cap].bytes;
    if (sum > r->max_bytes) break;
    keep++;
  }
  if (st != INS_OK) keep = 0;
  int all = keep;
  if (ins_mpi_allreduce(&keep, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "pre-trigger history: MPI_Allreduce failed");
  while (r->n > all) ring_drop_oldest(r);
  return INS_OK; /* a state that did not fit is dropped, not an error */
}

/* Write the kept states, oldest first, as steps of the extract's series. */
static ins_status prering_flush(ins_context ctx, ins_extract *ex) {
  ins_prering *r = ex->pre;
  if (!r || r->n == 0) return INS_OK;
  int64_t step = ctx->step;
  double time = ctx->time;
  ins_polydata cur = ex->pd;
  ins_status st = INS_OK;
  int written = 0;
  while (r->n > 0) {
    ins_prering_entry *en = &r->e[r->head];
    if (st == INS_OK) {
      ctx->step = en->step;
      ctx->time = en->time;
      ex->pd = en->pd;
      ex->unchanged = false;
      int64_t b0 = ctx->stats.bytes_written;
      st = ins_vtk_write_step(ctx, ex);
      ex->bytes += ctx->stats.bytes_written - b0;
      en->pd = ex->pd;
      if (st == INS_OK) written++;
    }
    ring_drop_oldest(r);
  }
  ex->pd = cur;
  ex->have_files = false; /* the files last written are not of ex->pd */
  ctx->step = step;
  ctx->time = time;
  ctx->stats.pre_trigger_states += written;
  return st;
}

/* ---------------------------------------------------------------- evaluation */

static ins_status log_firing(ins_context ctx, ins_trigger *t) {
  ins_queries *Q = ctx->queries;
  if (ctx->rank != 0) return INS_OK;
  if (t->message && ctx->verbose >= 1)
    fprintf(stderr, "insitu: trigger '%s' fired at step %lld (t = %.6g): %s\n", t->name,
            (long long)ctx->step, ctx->time, t->message);
  ins_err *e = &ctx->err;
  if (!Q->tcsv) {
    char path[1100];
    snprintf(path, sizeof path, "%s/triggers.csv", ctx->out_dir);
    INS_TRY(ins_mkdir_p(e, ctx->out_dir));
    Q->tcsv = fopen(path, "w");
    INS_CHECK(e, Q->tcsv, INS_ERR_IO, "triggers: cannot create %s: %s", path, strerror(errno));
    fprintf(Q->tcsv, "step,time,trigger,pre_states\n");
  }
  int pre = 0;
  for (int i = 0; i < t->n_pre_ex; i++) pre += ctx->extracts[t->pre_ex[i]].pre->n;
  if (fprintf(Q->tcsv, "%lld,%.17g,%s,%d\n", (long long)ctx->step, ctx->time, t->name, pre) < 0 ||
      fflush(Q->tcsv) != 0)
    return INS_ERR(e, INS_ERR_IO, "triggers: writing triggers.csv: %s", strerror(errno));
  long pos = ftell(Q->tcsv);
  if (pos > Q->tcsv_bytes) {
    ctx->stats.bytes_written += pos - Q->tcsv_bytes;
    Q->tcsv_bytes = pos;
  }
  return INS_OK;
}

ins_status ins_triggers_evaluate(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  if (!Q || Q->nt == 0) return INS_OK;
  ins_status result = INS_OK;
  ins_err first = {0};
  for (int i = 0; i < Q->nt; i++) {
    ins_trigger *t = &Q->t[i];
    double v = NAN;
    int at = 0;
    ins_err ee = {0};
    bool now = false;
    if (ins_expr_eval(&ee, t->when, Q->values, &v, &at) != INS_OK) {
      if (!t->eval_warned) { /* the same on every rank; said once */
        ins_err tmp = {0};
        ins_cfg_error_col(&tmp, &ctx->cfg, t->when_node, at,
                          "%s at step %lld; the condition counts as false", ee.msg,
                          (long long)ctx->step);
        ins_warn(ctx, "trigger '%s': %s", t->name, tmp.msg);
        t->eval_warned = true;
      }
    } else {
      now = ins_expr_true(v);
    }
    bool fire = t->edge == 2 ? now
                : t->edge == 0 ? (now && t->has_prev && !t->prev) || (now && !t->has_prev)
                               : (!now && t->has_prev && t->prev);
    t->prev = now;
    t->has_prev = true;
    if (fire) {
      t->fired++;
      ctx->stats.triggers_fired++;
      t->open = true;
      if (t->window_steps > 0) t->open_until_step = ctx->step + t->window_steps;
      else t->open_until_time = ctx->time + t->window_time;
      for (int k = 0; k < t->n_snap_ex; k++) ctx->extracts[t->snap_ex[k]].snap = true;
      ins_status st = log_firing(ctx, t);
      st = ins_agree(ctx, st, "trigger log");
      for (int k = 0; k < t->n_pre_ex && st == INS_OK; k++)
        st = prering_flush(ctx, &ctx->extracts[t->pre_ex[k]]);
      if (st != INS_OK && result == INS_OK) {
        result = st;
        first = ctx->err;
      }
    } else if (t->open) {
      if (t->window_steps > 0 ? ctx->step >= t->open_until_step : ctx->time > t->open_until_time)
        t->open = false;
    }
  }
  /* gates: open while any trigger's window naming them is open */
  for (int i = 0; i < ctx->n_extracts; i++) ctx->extracts[i].gate_open = false;
  for (int i = 0; i < Q->nt; i++) {
    ins_trigger *t = &Q->t[i];
    for (int k = 0; k < t->n_enable_ex; k++)
      if (t->open) ctx->extracts[t->enable_ex[k]].gate_open = true;
    for (int k = 0; k < t->n_pre_ex; k++)
      if (t->open) ctx->extracts[t->pre_ex[k]].gate_open = true;
  }
  for (int i = 0; i < Q->nt; i++)
    for (int k = 0; k < Q->t[i].n_enable_sc; k++) {
      bool open = false;
      for (int j = 0; j < Q->nt; j++)
        for (int m = 0; m < Q->t[j].n_enable_sc; m++)
          if (Q->t[j].enable_sc[m] == Q->t[i].enable_sc[k] && Q->t[j].open) open = true;
      ins_scenes_gate(ctx, Q->t[i].enable_sc[k], true, open);
    }
  if (result != INS_OK) ctx->err = first;
  return result;
}

void ins_triggers_free(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  for (int i = 0; i < Q->nt; i++) {
    ins_trigger *t = &Q->t[i];
    ins_expr_free(&t->when);
    ins_free(t->enable_ex);
    ins_free(t->enable_sc);
    ins_free(t->snap_ex);
    ins_free(t->pre_ex);
  }
  ins_free(Q->t);
  Q->t = NULL;
  Q->nt = 0;
  for (int i = 0; i < ctx->n_extracts; i++) ins_prering_free(&ctx->extracts[i].pre);
}
