# Benchmarks (not run by the test suite).  See bench/run.
bench_inc = include_directories('../tests')
bench_seva_exe = executable('bench_seva', files('bench_seva.c', '../tests/testutil.c'),
  include_directories : bench_inc,
  dependencies : [insitu_static_dep])
bench_volume_exe = executable('bench_volume',
  files('bench_volume.c', 'bench_util.c', '../tests/testutil.c'),
  include_directories : bench_inc,
  dependencies : [insitu_static_dep])
bench_sampling_exe = executable('bench_sampling',
  files('bench_sampling.c', 'bench_util.c', '../tests/testutil.c'),
  include_directories : bench_inc,
  c_args : deflate_dep.found() ? ['-DINS_HAVE_LIBDEFLATE=1'] : [],
  dependencies : [insitu_static_dep])
bench_render_exe = executable('bench_render', files('bench_render.c'),
  dependencies : [insitu_static_dep])
bench_real_mesh_exe = executable('bench_real_mesh',
  files('bench_real_mesh.c', 'bench_util.c', '../tests/testutil.c'),
  include_directories : bench_inc,
  dependencies : [insitu_static_dep])
bench_spin_exe = executable('bench_spin',
  files('bench_spin.c', 'bench_util.c', '../tests/testutil.c'),
  include_directories : bench_inc,
  dependencies : [insitu_static_dep, dependency('threads')])
# The renderer's floor: a bare OSMesa program drawing an extract piece's triangles
# (bench/osmesa_floor.c; docs/performance.md).
if osmesa_dep.found()
  osmesa_floor_exe = executable('osmesa_floor', files('osmesa_floor.c'),
    dependencies : [insitu_static_dep, osmesa_dep])
endif
# The extract writer's speed: one isosurface-sized piece, raw/compressed, fsync on/off,
# against one write() of the same bytes (docs/performance.md).
bench_writer_exe = executable('bench_writer', files('bench_writer.c'),
  include_directories : include_directories('../insitu/output'),
  dependencies : [insitu_static_dep])
