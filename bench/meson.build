# Benchmarks (not run by the test suite).  See bench/run.
bench_seva_exe = executable('bench_seva', files('bench_seva.c', '../tests/testutil.c'),
  include_directories : include_directories('../tests'),
  dependencies : [insitu_static_dep])
