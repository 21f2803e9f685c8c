# Fuzz targets (issue 7, item 8).  Each target is one .c defining
# LLVMFuzzerTestOneInput.  Two ways to build it:
#  - always (with the tests): linked with replay.c, a plain driver that feeds
#    the seed corpus and the regression inputs (inputs that once crashed) to
#    the same function; registered as the fuzz_<name>_replay tests.
#  - with -Dfuzzing=true (clang, see scripts/fuzz.sh): linked with libFuzzer's
#    main as fuzz_<name>, every object instrumented for coverage.
fuzz_dir = meson.current_source_dir()
fuzz_targets = {
  'config' : [files('fuzz_config.c'), [insitu_static_dep]],
  'mesh' : [files('fuzz_mesh.c'), [insitu_static_dep]],
}
if exodus_dep.found()
  fuzz_targets += {'exodus' : [files('fuzz_exodus.c', '../../adaptors/exo_model.c',
                                     '../../adaptors/exo_ncheck.c'),
                               [insitu_dep, exodus_dep, m_dep]]}
endif
# The viewer's request routing (viewer/ivroute.c: plain C, no libwebsockets needed).
fuzz_targets += {'viewer' : [files('fuzz_viewer.c', '../../viewer/ivroute.c'), []]}
fuzz_inc = include_directories('../../adaptors', '../../viewer')

foreach name, t : fuzz_targets
  if get_option('fuzzing')
    executable('fuzz_' + name, t[0], dependencies : t[1], include_directories : fuzz_inc,
      c_args : insitu_cargs, link_args : ['-fsanitize=fuzzer'])
  endif
  if get_option('tests').allowed()
    replay = executable('fuzz_' + name + '_replay', t[0] + files('replay.c'),
      dependencies : t[1], include_directories : fuzz_inc, c_args : insitu_cargs)
    test('fuzz_' + name + '_replay', replay,
      args : [fuzz_dir / 'corpus_' + name, fuzz_dir / 'regress_' + name],
      env : name == 'mesh' ? render_env : test_env, timeout : 300, suite : 'fuzz')
  endif
endforeach
