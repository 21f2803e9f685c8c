/*
 * exodus_replay -- play an Exodus II results file through the library step by
 * step, exactly as a live solver would: the same public API calls, the same
 * config file.  Under MPI each rank takes a contiguous share of the elements
 * (exo_model.c).  See docs/exodus_replay.md.
 *
 * Exit status: 0 success, 1 a file or library error, 2 a usage error.
 */
#include "exo_model.h"
#include "insitu.h"

#include <mpi.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct args {
  const char *file, *config, *out, *death;
  int first, last; /* 0: not given */
  int list, quiet, help;
} args;

static void usage(FILE *f) {
  fprintf(f,
          "usage: exodus_replay FILE [options]\n"
          "Replay an Exodus II results file through the insitu library, step by step.\n"
          "  --config FILE       YAML config (default: a surface extract with all nodal fields)\n"
          "  --out DIR           output directory (overrides output.dir of the config)\n"
          "  --death NAME        element variable marking dead elements (1 = dead)\n"
          "  --steps FIRST:LAST  Exodus steps to replay, 1-based, inclusive (FIRST:, :LAST, N)\n"
          "  --list              print blocks, variables and the fields made of them, then exit\n"
          "  --quiet             no per-step lines\n"
          "  --help              this text\n"
          "Per step, rank 0 prints: step S time T and the cells of each extract over all ranks.\n");
}

static int parse_int(const char *s, int *out) {
  char *end;
  long v = strtol(s, &end, 10);
  if (end == s || *end || v < 1 || v > 2000000000L) return -1;
  *out = (int)v;
  return 0;
}

static int parse_steps(const char *s, args *a) {
  const char *colon = strchr(s, ':');
  if (!colon) {
    if (parse_int(s, &a->first) < 0) return -1;
    a->last = a->first;
    return 0;
  }
  char buf[64];
  size_t l = (size_t)(colon - s);
  if (l >= sizeof buf) return -1;
  memcpy(buf, s, l);
  buf[l] = '\0';
  if (l > 0 && parse_int(buf, &a->first) < 0) return -1;
  if (colon[1] && parse_int(colon + 1, &a->last) < 0) return -1;
  if (a->first && a->last && a->first > a->last) return -1;
  return 0;
}

static int parse_args(int argc, char **argv, args *a, char *msg, size_t len) {
  memset(a, 0, sizeof *a);
  for (int i = 1; i < argc; i++) {
    const char *o = argv[i];
    const char **val = !strcmp(o, "--config")  ? &a->config
                       : !strcmp(o, "--out")   ? &a->out
                       : !strcmp(o, "--death") ? &a->death
                                               : NULL;
    if (val || !strcmp(o, "--steps")) {
      if (i + 1 >= argc) return snprintf(msg, len, "%s needs a value", o), -1;
      if (val)
        *val = argv[++i];
      else if (parse_steps(argv[++i], a) < 0)
        return snprintf(msg, len, "--steps %s: expected FIRST:LAST with 1 <= FIRST <= LAST",
                        argv[i]),
               -1;
    } else if (!strcmp(o, "--list"))
      a->list = 1;
    else if (!strcmp(o, "--quiet"))
      a->quiet = 1;
    else if (!strcmp(o, "--help") || !strcmp(o, "-h"))
      a->help = 1;
    else if (o[0] == '-' && o[1])
      return snprintf(msg, len, "unknown option %s", o), -1;
    else if (a->file)
      return snprintf(msg, len, "more than one input file (%s, %s)", a->file, o), -1;
    else
      a->file = o;
  }
  if (!a->help && !a->file) return snprintf(msg, len, "no Exodus file given"), -1;
  return 0;
}

/* Collective: 1 if any rank has ok == 0; the lowest such rank prints msg. */
static int any_failed(int ok, const char *msg) {
  int rank, size;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  int who = ok ? size : rank, low = size;
  MPI_Allreduce(&who, &low, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  if (low < size && rank == low) fprintf(stderr, "exodus_replay: %s\n", msg);
  return low < size;
}

/* Collective check of a library status: the lowest rank whose own call failed
 * (not INS_ERR_REMOTE) prints the message. */
static int lib_failed(ins_context ctx, ins_status st, const char *what) {
  char msg[1400];
  int first_hand = st != INS_OK && st != INS_ERR_REMOTE;
  snprintf(msg, sizeof msg, "%s: %s: %s", what, ins_status_string(st),
           ctx ? ins_last_error(ctx) : "");
  int failed = any_failed(!first_hand, msg);
  return failed || st != INS_OK;
}

/* YAML double-quoted scalar. */
static int yaml_quote(char *dst, size_t cap, const char *s) {
  size_t n = 0;
  if (cap < 3) return -1;
  dst[n++] = '"';
  for (; *s; s++) {
    if (n + 4 >= cap) return -1;
    if (*s == '"' || *s == '\\') dst[n++] = '\\';
    dst[n++] = *s;
  }
  dst[n++] = '"';
  dst[n] = '\0';
  return 0;
}

/* Default config: one surface extract carrying every nodal field. */
static char *default_config(const exo_model *m) {
  size_t cap = 256 + (size_t)m->n_nod_groups * (2 * EXO_NAME_MAX + 8);
  char *t = malloc(cap);
  if (!t) return NULL;
  size_t n = (size_t)snprintf(t, cap, "extracts:\n  surface:\n    type: surface\n");
  if (m->n_nod_groups > 0) {
    n += (size_t)snprintf(t + n, cap - n, "    fields: [");
    for (int i = 0; i < m->n_nod_groups; i++) {
      char q[2 * EXO_NAME_MAX + 4];
      if (yaml_quote(q, sizeof q, m->nod_groups[i].name) < 0) continue;
      n += (size_t)snprintf(t + n, cap - n, "%s%s", i ? ", " : "", q);
    }
    snprintf(t + n, cap - n, "]\n");
  }
  return t;
}

/* Mesh and field views: every rank adds every drawable block (possibly with
 * no elements), so block ids agree across ranks. */
static ins_status describe(ins_context ctx, exo_model *m, int *handle) {
  ins_status st = ins_mesh_set_coords_xyz(ctx, m->n_nodes, INS_FLOAT64, m->x, m->y, m->z);
  if (st == INS_OK) st = ins_mesh_set_global_node_ids(ctx, INS_INT64, m->node_gid);
  for (int b = 0; b < m->n_blocks && st == INS_OK; b++) {
    exo_block *bl = &m->blocks[b];
    handle[b] = -1;
    if (!bl->supported) continue;
    st = ins_mesh_add_block(ctx, (int)bl->id, bl->itype, bl->n, INS_INT64, bl->conn, 0, &handle[b]);
    if (st == INS_OK) st = ins_block_set_global_elem_ids(ctx, handle[b], INS_INT64, bl->gid);
    if (st == INS_OK && bl->has_death)
      st = ins_block_set_activity(ctx, handle[b], INS_UINT8, bl->active);
  }
  for (int i = 0; i < m->n_nod_groups && st == INS_OK; i++) {
    exo_group *g = &m->nod_groups[i];
    st = ins_field_nodal(ctx, g->name, g->kind, INS_FLOAT64, g->nodal);
  }
  for (int i = 0; i < m->n_elem_groups && st == INS_OK; i++) {
    exo_group *g = &m->elem_groups[i];
    for (int b = 0; b < m->n_blocks && st == INS_OK; b++)
      if (g->elem[b])
        st = ins_field_element(ctx, g->name, handle[b], g->kind, INS_FLOAT64, g->elem[b]);
  }
  return st;
}

/* Rank 0 prints the step and each extract's cells summed over ranks. */
static void report_step(ins_context ctx, int n_extracts, int64_t step, double time, int quiet) {
  int rank;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  if (!quiet && rank == 0) printf("step %lld time %.9g", (long long)step, time);
  for (int e = 0; e < n_extracts; e++) {
    const char *name = "?";
    double sec;
    int64_t bytes, cells = 0;
    long long local, total = 0;
    ins_status st = ins_get_extract_stats(ctx, e, &name, &sec, &bytes, &cells);
    local = st == INS_OK ? (long long)cells : -1;
    MPI_Reduce(&local, &total, 1, MPI_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    if (!quiet && rank == 0) printf(" %s %lld", name, total);
  }
  if (!quiet && rank == 0) {
    printf("\n");
    fflush(stdout);
  }
}

static int replay(const args *a, exo_model *m) {
  int rank;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  int first = 0, last = -1;
  if (m->n_steps > 0) {
    first = a->first ? a->first : 1;
    last = a->last ? a->last : m->n_steps;
    if (first > m->n_steps || last > m->n_steps) {
      if (rank == 0)
        fprintf(stderr, "exodus_replay: --steps %d:%d: %s has steps 1..%d\n", first, last, a->file,
                m->n_steps);
      return 2;
    }
  } else if (a->first || a->last) {
    if (rank == 0) fprintf(stderr, "exodus_replay: --steps: %s has no time steps\n", a->file);
    return 2;
  }

  char *text = NULL;
  const char **fields = calloc((size_t)(m->n_nod_groups + m->n_elem_groups + 1), sizeof *fields);
  int ok = fields != NULL;
  if (ok && !a->config) ok = (text = default_config(m)) != NULL;
  if (any_failed(ok, "out of memory")) {
    free(fields);
    free(text);
    return 1;
  }
  int nf = 0;
  for (int i = 0; i < m->n_nod_groups; i++) fields[nf++] = m->nod_groups[i].name;
  for (int i = 0; i < m->n_elem_groups; i++) fields[nf++] = m->elem_groups[i].name;

  ins_options opts;
  memset(&opts, 0, sizeof opts);
  opts.config_path = a->config;
  opts.config_text = a->config ? NULL : text;
  opts.output_dir = a->out ? a->out : a->config ? NULL : "exodus_replay_out";
  opts.verbose = 1;
  opts.fields = fields;
  ins_context ctx = NULL;
  int rc = 0;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &opts, &ctx);
  if (lib_failed(ctx, st, "creating the context")) rc = 1;

  int *handle = NULL;
  if (rc == 0) {
    handle = calloc((size_t)(m->n_blocks + 1), sizeof *handle);
    st = handle ? describe(ctx, m, handle) : INS_ERR_NOMEM;
    if (any_failed(st == INS_OK, handle ? ins_last_error(ctx) : "out of memory")) rc = 1;
  }
  ins_stats stats;
  memset(&stats, 0, sizeof stats);
  if (rc == 0) {
    st = ins_get_stats(ctx, &stats);
    if (any_failed(st == INS_OK, ins_last_error(ctx))) rc = 1;
  }

  /* A step whose extracts fail is reported and the replay goes on, as a solver
   * would (the library switches an extract off after output.max_failures);
   * a failed first step (the mesh commit) or a read error ends it. */
  int n_run = m->n_steps > 0 ? last - first + 1 : 1, bad_steps = 0;
  for (int i = 0; i < n_run && rc == 0; i++) {
    int step = m->n_steps > 0 ? first + i : 0;
    double time = m->n_steps > 0 ? m->times[step - 1] : 0.0;
    int rd = step > 0 ? exo_model_read_step(m, step) : 0;
    if (any_failed(rd == 0, m->err)) {
      rc = 1;
      break;
    }
    char what[96];
    snprintf(what, sizeof what, "step %d (time %.9g)", step, time);
    st = ins_execute(ctx, step, time);
    if (lib_failed(ctx, st, what)) {
      bad_steps++;
      if (i == 0) rc = 1;
    }
    report_step(ctx, stats.n_extracts, step, time, a->quiet);
  }
  if (bad_steps > 0) rc = 1;
  if (rc == 0 && ins_get_stats(ctx, &stats) == INS_OK && rank == 0 && !a->quiet)
    printf("replayed %lld steps in %.3f s (commit %.3f s, activity %.3f s)\n",
           (long long)stats.steps, stats.seconds_total, stats.seconds_setup,
           stats.seconds_activity);
  st = ins_context_destroy(&ctx);
  if (st != INS_OK) {
    fprintf(stderr, "exodus_replay: closing the context: %s\n", ins_status_string(st));
    rc = 1;
  }
  free(handle);
  free(fields);
  free(text);
  return rc;
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int rank, size;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  args a;
  char msg[512];
  int rc = 0;
  if (parse_args(argc, argv, &a, msg, sizeof msg) < 0) {
    if (rank == 0) {
      fprintf(stderr, "exodus_replay: %s\n", msg);
      usage(stderr);
    }
    rc = 2;
  } else if (a.help) {
    if (rank == 0) usage(stdout);
  } else {
    exo_model m;
    int opened = exo_model_open(&m, a.file, rank, size, a.death) == 0;
    if (any_failed(opened, m.err))
      rc = 1;
    else if (a.list) {
      if (rank == 0) exo_model_print(&m, stdout);
    } else {
      if (rank == 0 && m.n_long_names > 0)
        fprintf(stderr, "exodus_replay: warning: %d variables skipped (names of %d+ characters)\n",
                m.n_long_names, EXO_NAME_MAX);
      for (int b = 0; b < m.n_blocks; b++)
        if (rank == 0 && !m.blocks[b].supported && m.blocks[b].n_file > 0)
          fprintf(stderr,
                  "exodus_replay: warning: block %lld: element type %s not drawable, skipped\n",
                  (long long)m.blocks[b].id, m.blocks[b].type);
      rc = replay(&a, &m);
    }
    exo_model_close(&m);
  }
  MPI_Finalize();
  return rc;
}
