/*
 * main.c -- the mock transient FE solver: parses the command line, builds a
 * problem on every rank, advances it step by step and hands each step to the
 * insitu library through the adaptor.
 */
#include "mock.h"

#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct cli {
  const mock_problem *problem;
  mock_args a;
  int64_t steps;
  int64_t progress; /* print a step line every this many steps (0: steps/10) */
  double dt;
  double pace;      /* seconds of extra solver work per step (a sleep), 0: none */
  const char *config;
  const char *out;
  int verbose;
  int help;
  int set_elements, set_steps, set_dt;
} cli;

static void usage(FILE *f) {
  fprintf(f,
          "usage: mock_solver [options]\n"
          "A mock transient finite-element solver driving the insitu library "
          "(serial or under mpirun).\n\n"
          "  --problem NAME      problem to run (default impact)\n"
          "  --elements N        approximate element count (default: per problem)\n"
          "  --dims NX,NY,NZ     box only: hexes along x, y, z (instead of --elements)\n"
          "  --steps N           time steps (default: per problem)\n"
          "  --dt DT             time step (default: per problem)\n"
          "  --config FILE       insitu YAML config (default: the problem's built-in\n"
          "                      config, the same text as mock_solver/configs/NAME.yaml)\n"
          "  --out DIR           output directory (default out)\n"
          "  --seed S            seed of the box's random numbering (default 1, 0 = none)\n"
          "  --partition KIND    rcb (recursive coordinate bisection, default) or slab\n"
          "                      (equal-width slabs along x: ranks may get no elements)\n"
          "  --verbose N         library verbosity (0 silent, 1 warnings, 2 info)\n"
          "  --progress N        a step line every N steps (default: a tenth of the steps)\n"
          "  --pace SECONDS      sleep this long per step besides the solver's work (a slower\n"
          "                      solver, e.g. to watch a run live; default 0)\n"
          "  --quiet             no progress output (errors and the summary only)\n"
          "  --help              this text\n\n"
          "problems:\n");
  for (int i = 0; mock_problems[i]; i++) {
    const mock_problem *p = mock_problems[i];
    fprintf(f, "  %-8s %s\n           defaults: %lld elements, %lld steps, dt %g\n", p->name,
            p->summary, (long long)p->default_elements, (long long)p->default_steps,
            p->default_dt);
  }
  fprintf(f, "\nexit status: 0 ok, 1 setup failed, 2 bad arguments, "
             "3 finished but some insitu calls failed\n");
}

static int parse_i64(const char *s, int64_t lo, int64_t *out) {
  char *end;
  errno = 0;
  long long v = strtoll(s, &end, 10);
  if (errno || end == s || *end || v < lo) return 1;
  *out = v;
  return 0;
}

static int bad(int rank, const char *fmt, const char *arg) {
  if (rank == 0) {
    fprintf(stderr, "mock_solver: ");
    fprintf(stderr, fmt, arg);
    fprintf(stderr, "\n\n");
    usage(stderr);
  }
  return 2;
}

/* Returns 0, or the exit status (2) after printing the message and usage. */
static int parse(int argc, char **argv, int rank, cli *c) {
  enum { O_PROBLEM = 1, O_ELEMENTS, O_DIMS, O_STEPS, O_DT, O_CONFIG, O_OUT, O_SEED, O_PART,
         O_VERBOSE, O_QUIET, O_HELP, O_PROGRESS, O_PACE };
  static const struct option opts[] = {
      {"problem", required_argument, 0, O_PROBLEM}, {"elements", required_argument, 0, O_ELEMENTS},
      {"dims", required_argument, 0, O_DIMS},       {"steps", required_argument, 0, O_STEPS},
      {"dt", required_argument, 0, O_DT},           {"config", required_argument, 0, O_CONFIG},
      {"out", required_argument, 0, O_OUT},         {"seed", required_argument, 0, O_SEED},
      {"partition", required_argument, 0, O_PART},  {"verbose", required_argument, 0, O_VERBOSE},
      {"quiet", no_argument, 0, O_QUIET},           {"help", no_argument, 0, O_HELP},
      {"progress", required_argument, 0, O_PROGRESS}, {"pace", required_argument, 0, O_PACE},
      {0, 0, 0, 0}};
  memset(c, 0, sizeof *c);
  c->problem = mock_problem_find("impact");
  c->a.seed = 1;
  c->out = "out";
  c->verbose = 1;
  opterr = 0;
  int o;
  while ((o = getopt_long(argc, argv, "", opts, NULL)) != -1) {
    int64_t v;
    switch (o) {
    case O_PROBLEM:
      c->problem = mock_problem_find(optarg);
      if (!c->problem) return bad(rank, "unknown problem '%s'", optarg);
      break;
    case O_ELEMENTS:
      if (parse_i64(optarg, 1, &v)) return bad(rank, "--elements needs a positive integer, not '%s'", optarg);
      c->a.elements = v;
      c->set_elements = 1;
      break;
    case O_DIMS: {
      int d[3];
      char tail;
      if (sscanf(optarg, "%d,%d,%d%c", &d[0], &d[1], &d[2], &tail) != 3 || d[0] < 1 || d[1] < 1 ||
          d[2] < 1)
        return bad(rank, "--dims needs NX,NY,NZ (positive integers), not '%s'", optarg);
      memcpy(c->a.dims, d, sizeof d);
      break;
    }
    case O_STEPS:
      if (parse_i64(optarg, 0, &v) || v > INT_MAX)
        return bad(rank, "--steps needs a non-negative integer, not '%s'", optarg);
      c->steps = v;
      c->set_steps = 1;
      break;
    case O_DT: {
      char *end;
      c->dt = strtod(optarg, &end);
      if (end == optarg || *end || !(c->dt > 0.0) || c->dt > 1e300)
        return bad(rank, "--dt needs a positive number, not '%s'", optarg);
      c->set_dt = 1;
      break;
    }
    case O_CONFIG: c->config = optarg; break;
    case O_OUT:
      if (!*optarg) return bad(rank, "--out needs a directory%s", "");
      c->out = optarg;
      break;
    case O_SEED:
      if (parse_i64(optarg, 0, &v)) return bad(rank, "--seed needs a non-negative integer, not '%s'", optarg);
      c->a.seed = (uint64_t)v;
      break;
    case O_PART:
      if (strcmp(optarg, "rcb") == 0)
        c->a.slab = 0;
      else if (strcmp(optarg, "slab") == 0)
        c->a.slab = 1;
      else
        return bad(rank, "--partition is rcb or slab, not '%s'", optarg);
      break;
    case O_VERBOSE:
      if (parse_i64(optarg, 0, &v) || v > 2) return bad(rank, "--verbose is 0, 1 or 2, not '%s'", optarg);
      c->verbose = (int)v;
      break;
    case O_PROGRESS:
      if (parse_i64(optarg, 1, &v)) return bad(rank, "--progress needs a positive count, not '%s'", optarg);
      c->progress = v;
      break;
    case O_PACE: {
      char *end;
      errno = 0;
      double p = strtod(optarg, &end);
      if (errno || end == optarg || *end || !(p >= 0 && p <= 60))
        return bad(rank, "--pace needs seconds in [0, 60], not '%s'", optarg);
      c->pace = p;
      break;
    }
    case O_QUIET: c->a.quiet = 1; break;
    case O_HELP: c->help = 1; break;
    default:
      return bad(rank, "unknown or incomplete option '%s'", argv[optind - 1]);
    }
  }
  if (optind < argc) return bad(rank, "unexpected argument '%s'", argv[optind]);
  if (c->a.dims[0] && strcmp(c->problem->name, "box") != 0)
    return bad(rank, "--dims applies to the box problem only (not %s)", c->problem->name);
  if (c->a.dims[0] && c->set_elements)
    return bad(rank, "give --dims or --elements, not both%s", "");
  if (!c->set_elements) c->a.elements = c->problem->default_elements;
  if (!c->set_steps) c->steps = c->problem->default_steps;
  if (!c->set_dt) c->dt = c->problem->default_dt;
  return 0;
}

int main(int argc, char **argv) {
  /* MPI_THREAD_MULTIPLE lets the library's output.overlap thread call MPI
   * while the solver does (it falls back to synchronous steps otherwise). */
  int provided = MPI_THREAD_SINGLE;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_MULTIPLE, &provided);
  int rank, size;
  MPI_Comm comm = MPI_COMM_WORLD;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  cli c;
  int rc = parse(argc, argv, rank, &c);
  if (rc || c.help) {
    if (c.help && !rc && rank == 0) usage(stdout);
    MPI_Finalize();
    return rc;
  }
  const mock_problem *pb = c.problem;
  int quiet = c.a.quiet;

  void *state = NULL;
  mock_state view;
  memset(&view, 0, sizeof view);
  int fail = pb->setup(&c.a, comm, &state, &view) != 0, any = 0;
  MPI_Allreduce(&fail, &any, 1, MPI_INT, MPI_MAX, comm);
  if (any) {
    if (!fail) pb->destroy(state);
    if (rank == 0) fprintf(stderr, "mock_solver: setting up the %s problem failed\n", pb->name);
    MPI_Finalize();
    return 1;
  }
  if (!c.set_dt && pb->stable_dt) c.dt = pb->stable_dt(state);
  if (!quiet && rank == 0) {
    char desc[512];
    pb->describe(state, desc, sizeof desc);
    printf("mock_solver: %s\n", desc);
    printf("mock_solver: insitu %s, %d rank%s, %lld steps, dt %g, config %s, output %s\n",
           ins_version(), size, size > 1 ? "s" : "", (long long)c.steps, c.dt,
           c.config ? c.config : "(built-in)", c.out);
    fflush(stdout);
  }

  mock_adaptor_opts ao = {.config_path = c.config,
                          .config_text = pb->default_config,
                          .out_dir = c.out,
                          .verbose = quiet ? 0 : c.verbose,
                          .max_steps = c.steps};
  mock_adaptor *ad = mock_adaptor_create(comm, &view, &ao);
  if (!ad) {
    fprintf(stderr, "mock_solver: out of memory creating the adaptor\n");
    pb->destroy(state);
    MPI_Finalize();
    return 1;
  }

  double t_start = MPI_Wtime(), t_solver = 0.0;
  int64_t every = c.progress > 0 ? c.progress : c.steps >= 10 ? c.steps / 10 : 1;
  for (int64_t s = 0; s < c.steps; s++) {
    double t = (double)s * c.dt, t0 = MPI_Wtime();
    pb->advance(state, s, t);
    if (c.pace > 0) {
      struct timespec ts = {(time_t)c.pace, (long)((c.pace - (double)(time_t)c.pace) * 1e9)};
      while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
      }
    }
    t_solver += MPI_Wtime() - t0;
    mock_adaptor_execute(ad, s, t);
    if (!quiet && ((s + 1) % every == 0 || s + 1 == c.steps)) {
      int64_t f = pb->failed(state), ft = 0;
      MPI_Reduce(&f, &ft, 1, MPI_INT64_T, MPI_SUM, 0, comm);
      if (rank == 0) {
        printf("step %6lld  t %10.5f  failed elements %lld\n", (long long)s, t, (long long)ft);
        fflush(stdout);
      }
    }
  }
  double wall = MPI_Wtime() - t_start, solver_max = 0.0;
  MPI_Reduce(&t_solver, &solver_max, 1, MPI_DOUBLE, MPI_MAX, 0, comm);

  mock_adaptor_summary(ad, stdout);
  if (rank == 0) {
    printf("  solver time %.6f s (max over ranks), wall time %.6f s\n", solver_max, wall);
    double f;
    /* The flow problem's wake probe (D = U = 1): St = f D / U. */
    if (strcmp(pb->name, "flow") == 0 && mock_adaptor_probe_frequency(ad, "wake", 1, &f))
      printf("  measured Strouhal number (probe 'wake', v at (4, 0, 1)): St = %.4f (built with "
             "0.21)\n", f);
    fflush(stdout);
  }
  int64_t fails = mock_adaptor_destroy(&ad), fails_all = 0;
  MPI_Allreduce(&fails, &fails_all, 1, MPI_INT64_T, MPI_SUM, comm);
  pb->destroy(state);
  if (rank == 0 && fails_all)
    fprintf(stderr, "mock_solver: finished, but %lld insitu calls failed\n", (long long)fails_all);
  MPI_Finalize();
  return fails_all ? 3 : 0;
}
