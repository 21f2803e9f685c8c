// cxx_example.cpp -- a C++ "solver" using insitu.h directly: the mock solver's
// box problem (NX x NY x NZ hexes on [0,1]^3, the same analytic fields) split
// over the MPI ranks in slabs along z, with std::vector storage and the
// context held by a std::unique_ptr whose deleter calls ins_context_destroy.
//
// usage: cxx_example NX NY NZ STEPS CONFIG OUTDIR   (t = step * 0.01)
#include "insitu.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

struct context_deleter {
  void operator()(ins_context_s *c) const {
    ins_context ctx = c;
    ins_context_destroy(&ctx);
  }
};
using context_ptr = std::unique_ptr<ins_context_s, context_deleter>;

// A failed call becomes an exception carrying the library's message.
void check(ins_context ctx, ins_status st, const char *what) {
  if (st != INS_OK)
    throw std::runtime_error(std::string(what) + ": " + ins_status_string(st) + ": " +
                             (ctx ? ins_last_error(ctx) : ""));
}

struct box {
  int nx, ny, nz, k0, k1;
  std::vector<double> xyz, pressure, vel, cx;
  std::vector<float> temperature, density;
  std::vector<int64_t> conn, gnode, gelem;

  int64_t node(int i, int j, int k) const {
    return (static_cast<int64_t>(k - k0) * (ny + 1) + j) * (nx + 1) + i;
  }

  box(int nx_, int ny_, int nz_, int rank, int size) : nx(nx_), ny(ny_), nz(nz_) {
    k0 = nz * rank / size;
    k1 = nz * (rank + 1) / size;
    const int64_t nn = k1 > k0 ? static_cast<int64_t>(nx + 1) * (ny + 1) * (k1 - k0 + 1) : 0;
    xyz.resize(3 * nn);
    gnode.resize(nn);
    temperature.resize(nn);
    pressure.resize(nn);
    vel.resize(3 * nn);
    for (int k = k0; nn > 0 && k <= k1; k++)
      for (int j = 0; j <= ny; j++)
        for (int i = 0; i <= nx; i++) {
          const int64_t s = node(i, j, k);
          double x = double(i) / nx, y = double(j) / ny, z = double(k) / nz;
          xyz[3 * s] = x;
          xyz[3 * s + 1] = y;
          xyz[3 * s + 2] = z;
          gnode[s] = (static_cast<int64_t>(k) * (ny + 1) + j) * (nx + 1) + i;
          temperature[s] = static_cast<float>(300.0 + 50.0 * x + 20.0 * y * y + 10.0 * z);
        }
    for (int k = k0; k < k1; k++)
      for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
          const int64_t c[8] = {node(i, j, k),
                                node(i + 1, j, k),
                                node(i + 1, j + 1, k),
                                node(i, j + 1, k),
                                node(i, j, k + 1),
                                node(i + 1, j, k + 1),
                                node(i + 1, j + 1, k + 1),
                                node(i, j + 1, k + 1)};
          double sx = 0.0;
          for (int64_t v : c) {
            conn.push_back(v);
            sx += xyz[3 * v];
          }
          cx.push_back(sx / 8.0);
          gelem.push_back((static_cast<int64_t>(k) * ny + j) * nx + i + 1);
        }
    density.resize(cx.size());
  }

  void advance(double t) {
    const double pi = M_PI, c = 0.5;
    for (size_t n = 0; n < pressure.size(); n++) {
      const double x = xyz[3 * n], y = xyz[3 * n + 1], z = xyz[3 * n + 2];
      const double ph = 2.0 * pi * (x - c * t);
      pressure[n] = std::sin(ph) * std::cos(pi * y) * std::cos(0.5 * pi * z);
      vel[3 * n] = 1.0 + 0.5 * std::sin(ph);
      vel[3 * n + 1] = 0.25 * std::cos(pi * y) * std::sin(2.0 * pi * t);
      vel[3 * n + 2] = 0.1 * std::sin(pi * z);
    }
    for (size_t e = 0; e < density.size(); e++)
      density[e] = static_cast<float>(1000.0 * (1.0 + 0.05 * std::sin(2.0 * pi * (cx[e] - c * t))));
  }
};

int run(int argc, char **argv, int rank, int size) {
  if (argc != 7) {
    if (rank == 0) std::fprintf(stderr, "usage: cxx_example NX NY NZ STEPS CONFIG OUTDIR\n");
    return 2;
  }
  box b(std::atoi(argv[1]), std::atoi(argv[2]), std::atoi(argv[3]), rank, size);
  const int steps = std::atoi(argv[4]);
  const char *fields[] = {"pressure", "velocity", "temperature", "density", nullptr};
  ins_options opts{};
  opts.config_path = argv[5];
  opts.output_dir = argv[6];
  opts.verbose = 1;
  opts.fields = fields;
  ins_context raw = nullptr;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &opts, &raw);
  context_ptr ctx(raw);
  check(raw, st, "ins_context_create_ext");

  check(raw,
        ins_mesh_set_coords(raw, static_cast<int64_t>(b.gnode.size()), INS_FLOAT64, b.xyz.data()),
        "ins_mesh_set_coords");
  check(raw, ins_mesh_set_global_node_ids(raw, INS_INT64, b.gnode.data()),
        "ins_mesh_set_global_node_ids");
  int blk = -1;
  check(raw,
        ins_mesh_add_block(raw, 1, INS_HEX8, static_cast<int64_t>(b.gelem.size()), INS_INT64,
                           b.conn.data(), 0, &blk),
        "ins_mesh_add_block");
  check(raw, ins_block_set_global_elem_ids(raw, blk, INS_INT64, b.gelem.data()),
        "ins_block_set_global_elem_ids");
  check(raw, ins_field_nodal(raw, "pressure", INS_SCALAR, INS_FLOAT64, b.pressure.data()),
        "pressure");
  check(raw, ins_field_nodal(raw, "velocity", INS_VECTOR, INS_FLOAT64, b.vel.data()), "velocity");
  check(raw, ins_field_nodal(raw, "temperature", INS_SCALAR, INS_FLOAT32, b.temperature.data()),
        "temperature");
  check(raw, ins_field_element(raw, "density", blk, INS_SCALAR, INS_FLOAT32, b.density.data()),
        "density");

  for (int s = 0; s < steps; s++) {
    const double t = s * 0.01;
    b.advance(t);
    check(raw, ins_execute(raw, s, t), "ins_execute");
  }
  ins_stats stats{};
  check(raw, ins_get_stats(raw, &stats), "ins_get_stats");
  for (int i = 0; i < stats.n_extracts; i++) {
    const char *name = nullptr;
    double secs = 0.0;
    int64_t bytes = 0, cells = 0;
    check(raw, ins_get_extract_stats(raw, i, &name, &secs, &bytes, &cells),
          "ins_get_extract_stats");
    long long local = cells, total = 0;
    MPI_Reduce(&local, &total, 1, MPI_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    if (rank == 0) std::printf("extract %s: %lld cells\n", name, total);
  }
  ins_context done = ctx.release();
  check(nullptr, ins_context_destroy(&done), "ins_context_destroy");
  return 0;
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int rank = 0, size = 1, rc = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  try {
    rc = run(argc, argv, rank, size);
  } catch (const std::exception &e) {
    std::fprintf(stderr, "cxx_example: %s\n", e.what());
    rc = 1;
  }
  MPI_Finalize();
  return rc;
}
