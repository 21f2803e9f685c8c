/* insitu-render -- re-render the scenes of a config from an extract database
 * written by the library (docs/rendering.md, "Re-rendering after the run").
 *
 *   insitu-render DIR --config scenes.yaml [--out OUTDIR] [--inbetween N] [-q]
 *
 * DIR holds the extracts' .pvd series (the run's output.dir).  The config is
 * an insitu config: its `scenes:` are rendered, its `extracts:` name the
 * series (DIR/<name>.pvd); without an `extracts:` section every .pvd in DIR
 * is declared as an extract of that name.  Frames go to OUTDIR (default
 * DIR/rendered), recorder paths being relative to it.  Under MPI each rank
 * reads the pieces r, r+P, ... of every step and the frames are composited as
 * in situ. */
#include "insitu.h"
#include "replay.h"

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void usage(void) {
  fprintf(stderr, "usage: insitu-render DIR --config scenes.yaml [--out OUTDIR] [--inbetween N] [-q]\n");
}

static char *read_text(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  size_t cap = 1 << 16, n = 0;
  char *b = malloc(cap);
  while (b) {
    size_t got = fread(b + n, 1, cap - n - 1, f);
    n += got;
    if (n + 1 < cap) break;
    char *nb = realloc(b, 2 * cap);
    if (!nb) free(b);
    b = nb;
    cap *= 2;
  }
  fclose(f);
  if (b) b[n] = 0;
  return b;
}

/* Does the YAML text have a top-level `extracts:` key? */
static int has_extracts(const char *t) {
  for (const char *p = t; p; p = strchr(p, '\n')) {
    if (*p == '\n') p++;
    if (strncmp(p, "extracts:", 9) == 0 || strncmp(p, "extracts :", 10) == 0) return 1;
  }
  return 0;
}

/* The config with `extracts:` declaring every DIR/<name>.pvd appended. */
static char *with_extracts(char *text, const char *dir) {
  DIR *d = opendir(dir);
  if (!d) return text;
  size_t len = strlen(text), cap = len + 64;
  char *out = malloc(cap);
  if (!out) return text;
  memcpy(out, text, len + 1);
  const char *head = "\nextracts:\n";
  struct dirent *de;
  int any = 0;
  while ((de = readdir(d))) {
    size_t n = strlen(de->d_name);
    if (n < 5 || strcmp(de->d_name + n - 4, ".pvd") != 0) continue;
    size_t need = strlen(out) + n + 64;
    if (need > cap) {
      char *no = realloc(out, need * 2);
      if (!no) break;
      out = no;
      cap = need * 2;
    }
    if (!any) strcat(out, head);
    any = 1;
    snprintf(out + strlen(out), cap - strlen(out), "  %.*s: {type: surface}\n", (int)(n - 4),
             de->d_name);
  }
  closedir(d);
  free(text);
  return out;
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int rank;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  const char *dir = NULL, *config = NULL, *out = NULL;
  ins_replay_opts opt = {.inbetween = -1};
  int verbose = 1, bad = 0;
  for (int i = 1; i < argc; i++) {
    if (strcmp(argv[i], "--config") == 0 && i + 1 < argc) config = argv[++i];
    else if (strcmp(argv[i], "--out") == 0 && i + 1 < argc) out = argv[++i];
    else if (strcmp(argv[i], "--inbetween") == 0 && i + 1 < argc) opt.inbetween = atol(argv[++i]);
    else if (strcmp(argv[i], "-q") == 0) verbose = 0;
    else if (argv[i][0] != '-' && !dir) dir = argv[i];
    else bad = 1;
  }
  if (bad || !dir || !config || opt.inbetween < -1) {
    if (rank == 0) usage();
    MPI_Finalize();
    return 2;
  }
  char outbuf[4096];
  if (!out) {
    snprintf(outbuf, sizeof outbuf, "%s/rendered", dir);
    out = outbuf;
  }
  char *text = read_text(config);
  if (!text) {
    if (rank == 0) fprintf(stderr, "insitu-render: cannot read %s\n", config);
    MPI_Finalize();
    return 1;
  }
  if (!has_extracts(text)) text = with_extracts(text, dir);
  ins_options o = {0};
  o.config_text = text;
  o.output_dir = out;
  o.verbose = verbose;
  ins_context ctx = NULL;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st == INS_OK) st = ins_replay_run(ctx, dir, &opt);
  if (st != INS_OK && rank == 0)
    fprintf(stderr, "insitu-render: %s: %s\n", ins_status_string(st), ctx ? ins_last_error(ctx) : "");
  ins_status ds = ins_context_destroy(&ctx);
  if (st == INS_OK && ds != INS_OK && rank == 0) fprintf(stderr, "insitu-render: closing: %s\n", ins_status_string(ds));
  free(text);
  MPI_Finalize();
  return st == INS_OK && ds == INS_OK ? 0 : 1;
}
