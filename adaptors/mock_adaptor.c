/*
 * mock_adaptor.c -- the mock solver's side of the insitu API.  Uses only the
 * public header: this is what a real solver's adaptor looks like.
 */
#include "mock_adaptor.h"

#include <stdlib.h>
#include <string.h>

struct mock_adaptor {
  MPI_Comm comm;
  int rank, size;
  ins_context ctx;       /* NULL when the library could not be set up */
  int64_t failures;
  int64_t n_steps, max_steps;
  double *step_seconds;  /* wall time of each ins_execute() on this rank */
  const char *names[MOCK_MAX_FIELDS + 1];
};

static double now(void) { return MPI_Wtime(); }

static ins_status check(mock_adaptor *ad, ins_status st, const char *what) {
  if (st != INS_OK) {
    ad->failures++;
    fprintf(stderr, "mock_solver[rank %d]: %s failed: %s: %s\n", ad->rank, what,
            ins_status_string(st), ad->ctx ? ins_last_error(ad->ctx) : "(no context)");
  }
  return st;
}
#define CALL(ad, fn, ...) check((ad), fn(__VA_ARGS__), #fn)

static void field_names(mock_adaptor *ad, const mock_state *s) {
  int n = 0;
  for (int i = 0; i < s->n_fields; i++) {
    int dup = 0;
    for (int j = 0; j < n; j++) dup |= strcmp(ad->names[j], s->fields[i].name) == 0;
    if (!dup) ad->names[n++] = s->fields[i].name;
  }
  ad->names[n] = NULL;
}

static void describe(mock_adaptor *ad, const mock_state *s) {
  ins_context c = ad->ctx;
  if (s->xyz)
    CALL(ad, ins_mesh_set_coords, c, s->n_nodes, s->coord_type, s->xyz);
  else
    CALL(ad, ins_mesh_set_coords_xyz, c, s->n_nodes, s->coord_type, s->x, s->y, s->z);
  if (s->node_gid) CALL(ad, ins_mesh_set_global_node_ids, c, s->node_gid_type, s->node_gid);
  if (s->coords_static) CALL(ad, ins_mesh_set_coords_static, c, 1);
  int handle[MOCK_MAX_BLOCKS];
  for (int b = 0; b < s->n_blocks; b++) {
    const mock_block_desc *d = &s->blocks[b];
    handle[b] = -1;
    if (CALL(ad, ins_mesh_add_block, c, d->id, d->type, d->n, d->conn_type, d->conn, d->base,
             &handle[b]) != INS_OK)
      continue;
    CALL(ad, ins_block_set_material, c, handle[b], d->material);
    if (d->gid) CALL(ad, ins_block_set_global_elem_ids, c, handle[b], d->gid_type, d->gid);
    if (d->act) CALL(ad, ins_block_set_activity, c, handle[b], d->act_type, d->act);
  }
  for (int i = 0; i < s->n_fields; i++) {
    const mock_field_desc *f = &s->fields[i];
    if (f->assoc == INS_ELEMENT) {
      if (handle[f->block] >= 0)
        CALL(ad, ins_field_element, c, f->name, handle[f->block], f->kind, f->type, f->data);
    } else if (f->data) {
      CALL(ad, ins_field_nodal, c, f->name, f->kind, f->type, f->data);
    } else {
      CALL(ad, ins_field_nodal_components, c, f->name, f->kind, f->type, f->comp);
    }
  }
}

mock_adaptor *mock_adaptor_create(MPI_Comm comm, const mock_state *s, const mock_adaptor_opts *o) {
  mock_adaptor *ad = calloc(1, sizeof *ad);
  if (!ad) return NULL;
  ad->comm = comm;
  MPI_Comm_rank(comm, &ad->rank);
  MPI_Comm_size(comm, &ad->size);
  ad->max_steps = o->max_steps > 0 ? o->max_steps : 1;
  ad->step_seconds = calloc((size_t)ad->max_steps, sizeof(double));
  if (!ad->step_seconds) {
    free(ad);
    return NULL;
  }
  field_names(ad, s);
  ins_options io;
  memset(&io, 0, sizeof io);
  io.config_path = o->config_path;
  io.config_text = o->config_path ? NULL : o->config_text;
  io.output_dir = o->out_dir;
  io.verbose = o->verbose;
  io.fields = ad->names;
  ins_status st = ins_context_create_ext(comm, &io, &ad->ctx);
  if (check(ad, st, "ins_context_create_ext") != INS_OK) {
    /* The handle stays readable for the message; destroy it in every case and
     * run the solver without co-processing. */
    ins_context_destroy(&ad->ctx);
    return ad;
  }
  describe(ad, s);
  return ad;
}

ins_status mock_adaptor_execute(mock_adaptor *ad, int64_t step, double time) {
  if (!ad->ctx) return INS_OK;
  double t0 = now();
  ins_status st = CALL(ad, ins_execute, ad->ctx, step, time);
  double dt = now() - t0;
  if (ad->n_steps < ad->max_steps) ad->step_seconds[ad->n_steps] = dt;
  ad->n_steps++;
  return st;
}

int64_t mock_adaptor_failures(const mock_adaptor *ad) { return ad ? ad->failures : 0; }

static void human(char *buf, size_t n, double bytes) {
  const char *unit[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int u = 0;
  while (bytes >= 1024.0 && u < 4) {
    bytes /= 1024.0;
    u++;
  }
  snprintf(buf, n, u ? "%.2f %s" : "%.0f %s", bytes, unit[u]);
}

void mock_adaptor_summary(mock_adaptor *ad, FILE *out) {
  int have = ad->ctx != NULL, all_have = 0;
  MPI_Allreduce(&have, &all_have, 1, MPI_INT, MPI_MIN, ad->comm);
  int64_t fails = 0;
  MPI_Reduce(&ad->failures, &fails, 1, MPI_INT64_T, MPI_SUM, 0, ad->comm);
  if (!all_have) {
    if (ad->rank == 0)
      fprintf(out, "insitu: library not available (%lld failed calls), nothing extracted\n",
              (long long)fails);
    return;
  }
  ins_stats s;
  memset(&s, 0, sizeof s);
  CALL(ad, ins_get_stats, ad->ctx, &s);

  /* Per step: the slowest rank sets the pace. */
  int64_t n = ad->n_steps < ad->max_steps ? ad->n_steps : ad->max_steps;
  double *slow = calloc((size_t)(n > 0 ? n : 1), sizeof(double));
  if (!slow) return;
  if (n > 0) MPI_Reduce(ad->step_seconds, slow, (int)n, MPI_DOUBLE, MPI_MAX, 0, ad->comm);
  int64_t loc[3] = {s.bytes_written, s.raw_state_bytes, s.output_steps}, sum[3] = {0, 0, 0};
  MPI_Reduce(loc, sum, 3, MPI_INT64_T, MPI_SUM, 0, ad->comm);
  double lsec[4] = {s.seconds_total, s.seconds_setup, s.seconds_activity, s.seconds_background},
         msec[4] = {0, 0, 0, 0};
  MPI_Reduce(lsec, msec, 4, MPI_DOUBLE, MPI_MAX, 0, ad->comm);

  if (ad->rank == 0) {
    double mean = 0.0, max = 0.0, rest = 0.0;
    for (int64_t i = 0; i < n; i++) {
      mean += slow[i];
      if (i > 0) rest += slow[i];
      if (slow[i] > max) max = slow[i];
    }
    fprintf(out, "insitu summary (%d rank%s, %lld steps, %lld failed calls)\n", ad->size,
            ad->size > 1 ? "s" : "", (long long)ad->n_steps, (long long)fails);
    fprintf(out, "  library time per step: mean %.6f s, max %.6f s (slowest rank)\n",
            n ? mean / (double)n : 0.0, max);
    fprintf(out, "  first step (mesh commit): %.6f s; later steps mean %.6f s\n", n ? slow[0] : 0.0,
            n > 1 ? rest / (double)(n - 1) : 0.0);
    fprintf(out, "  library total %.6f s, setup %.6f s, activity updates %.6f s (max over ranks)\n",
            msec[0], msec[1], msec[2]);
    if (msec[3] > 0)
      fprintf(out,
              "  output thread (output.overlap): %.6f s in all, %.6f s per step beside the solver "
              "(max over ranks; not in the figures above)\n",
              msec[3], ad->n_steps > 0 ? msec[3] / (double)ad->n_steps : 0.0);
    if (s.live_port > 0) /* output.live: rank 0's server */
      fprintf(out,
              "  live (port %d): %lld viewer connections, %lld states sent, %lld dropped "
              "(slow viewers)\n",
              s.live_port, (long long)s.live_viewers, (long long)s.live_states_sent,
              (long long)s.live_states_dropped);
  }
  free(slow);

  int n_ex = s.n_extracts;
  MPI_Bcast(&n_ex, 1, MPI_INT, 0, ad->comm);
  if (ad->rank == 0 && n_ex > 0)
    fprintf(out, "  %-20s %12s %14s %12s\n", "extract", "seconds", "bytes", "cells");
  for (int i = 0; i < n_ex; i++) {
    const char *name = "?";
    double sec = 0.0, msx = 0.0;
    int64_t v[2] = {0, 0}, vs[2] = {0, 0};
    if (i < s.n_extracts &&
        CALL(ad, ins_get_extract_stats, ad->ctx, i, &name, &sec, &v[0], &v[1]) != INS_OK)
      name = "?";
    MPI_Reduce(&sec, &msx, 1, MPI_DOUBLE, MPI_MAX, 0, ad->comm);
    MPI_Reduce(v, vs, 2, MPI_INT64_T, MPI_SUM, 0, ad->comm);
    if (ad->rank == 0)
      fprintf(out, "  %-20s %12.6f %14lld %12lld\n", name, msx, (long long)vs[0], (long long)vs[1]);
  }

  if (ad->rank == 0) {
    char w[32], r[32], rt[32];
    double raw_total = (double)sum[1] * (double)ad->n_steps;
    human(w, sizeof w, (double)sum[0]);
    human(r, sizeof r, (double)sum[1]);
    human(rt, sizeof rt, raw_total);
    fprintf(out, "  bytes written: %lld (%s) at %lld output steps (summed over ranks)\n",
            (long long)sum[0], w, ad->size ? (long long)(sum[2] / ad->size) : 0LL);
    if (s.triggers_fired > 0)
      fprintf(out, "  triggers fired: %lld times, %lld pre-trigger states written\n",
              (long long)s.triggers_fired, (long long)s.pre_trigger_states);
    fprintf(out, "  raw state: %lld bytes per step (%s) x %lld steps = %.0f (%s)\n",
            (long long)sum[1], r, (long long)ad->n_steps, raw_total, rt);
    if (sum[0] > 0)
      fprintf(out, "  reduction factor: %.1f\n", raw_total / (double)sum[0]);
    else
      fprintf(out, "  reduction factor: n/a (nothing written)\n");
  }
}

int mock_adaptor_probe_frequency(mock_adaptor *ad, const char *probe_set, int index, double *hz) {
  if (!ad || !ad->ctx) return 0;
  return ins_get_probe_frequency(ad->ctx, probe_set, index, hz) == INS_OK;
}

int64_t mock_adaptor_destroy(mock_adaptor **pad) {
  if (!pad || !*pad) return 0;
  mock_adaptor *ad = *pad;
  if (ad->ctx) CALL(ad, ins_context_destroy, &ad->ctx);
  int64_t failures = ad->failures;
  free(ad->step_seconds);
  free(ad);
  *pad = NULL;
  return failures;
}
