# Benchmarks (not run by the test suite).  See bench/run.
