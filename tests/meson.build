# Tests.  Add yours to one of the dictionaries below:
#   unit_tests : name -> sources, run once (1 process, MPI singleton)
#   mpi_tests  : name -> sources, run at 1, 2 and 4 ranks under mpirun
#   py_tests   : name -> [script, args...], run with /usr/bin/python3 (VTK readers)
# Tests link the static library, so the private headers' symbols are available.
mpirun = find_program('mpirun', required : false)
# Under AddressSanitizer (scripts/test.sh), LeakSanitizer needs full stack
# unwinding to recognise Open MPI's own allocations (its plugins have no frame
# pointers) and suppress them (lsan.supp).  Full unwinding makes llvmpipe's
# many allocations far too slow, so the tests that render run with leak
# detection off; the library's own memory is still checked there through the
# allocator seam (ins__alloc_live_bytes back to its baseline).
env_vars = {
  'OMPI_ALLOW_RUN_AS_ROOT' : '1',
  'OMPI_ALLOW_RUN_AS_ROOT_CONFIRM' : '1',
  'OMPI_MCA_rmaps_base_oversubscribe' : '1',
  'OMPI_MCA_btl' : 'self,vader',
  'INS_SOURCE_ROOT' : meson.project_source_root(),
  'INS_BUILD_ROOT' : meson.project_build_root(),
  'INS_SHARED_DIR' : meson.project_source_root() / '..' / 'shared',
  'LSAN_OPTIONS' : 'suppressions=' + meson.project_source_root() / 'tests' / 'lsan.supp' + ':print_suppressions=0',
}
test_env = environment(env_vars)
test_env.set('ASAN_OPTIONS', 'detect_leaks=1:fast_unwind_on_malloc=0:malloc_context_size=16')
render_env = environment(env_vars)
render_env.set('ASAN_OPTIONS', 'detect_leaks=0')
render_tests = ['render', 'recorder', 'composite', 'scene', 'hardening', 'badinput', 'async', 'reload',
  'planar_mpi']

test_common = files('testutil.c', 'testmain.c')

unit_tests = {
  'io' : files('test_io.c'),
  'polydata' : files('test_polydata.c'),
  'colormap' : files('test_colormap.c'),
  'render' : files('test_render.c'),
  'recorder' : files('test_recorder.c'),
  'iso' : files('test_iso.c'),
  'threshold' : files('test_threshold.c'),
  'derive' : files('test_derive.c'),
  'edges' : files('test_edges.c'),
  'locate' : files('test_locate.c'),
  'vgrid' : files('test_vgrid.c'),
  'probe' : files('test_probe.c'),
  'strided' : files('test_strided.c'),
  'planar' : files('test_planar.c'),
  'wall_shear' : files('test_wall_shear.c'),
  'clip' : files('test_clip.c'),
  'alloc' : files('test_alloc.c'),
  'pool' : files('test_pool.c'),
  'seva' : files('test_seva.c'),
  'surface' : files('test_surface.c'),
  'keep' : files('test_keep.c'),
  'policies' : files('test_policies.c'),
  'config' : files('test_config.c'),
  'expr' : files('test_expr.c'),
  'badinput' : files('test_badinput.c'),
}

mpi_tests = {
  'vtkio' : files('test_vtkio.c'),
  'composite' : files('test_composite.c'),
  'scene' : files('test_scene.c'),
  'trace' : files('test_trace.c'),
  'planar_mpi' : files('test_planar_mpi.c'),
  'volume_mpi' : files('test_volume_mpi.c'),
  'context' : files('test_context.c'),
  'partitions' : files('test_partitions.c'),
  'seams' : files('test_seams.c'),
  'acoustic' : files('test_acoustic.c', '../mock_solver/acoustic.c'),
  'async' : files('test_async.c'),
  'reload' : files('test_reload.c'),
}

py_tests = {
  'read_vtk' : [files('read_vtk.py'), '--self-test'],
  'mock_solver' : [files('test_mock_solver.py'), mock_solver_exe.full_path()],
  'kill' : [files('../scripts/kill_test.py'), mock_solver_exe.full_path(), '--kills', '20',
    '--quick', '--vtk'],
  'volume_extracts' : [files('test_volume_extracts.py'), mock_solver_exe.full_path()],
  'insitu_render' : [files('test_insitu_render.py'), mock_solver_exe.full_path(),
    insitu_render_exe.full_path()],
  'scenes_index' : [files('test_scenes_index.py'), mock_solver_exe.full_path()],
}

foreach name, srcs : unit_tests
  exe = executable('test_' + name, srcs + test_common,
    dependencies : [insitu_static_dep, cmocka_dep], c_args : insitu_cargs)
  test(name, exe, env : render_tests.contains(name) ? render_env : test_env, timeout : 300,
    suite : 'unit')
endforeach

foreach name, srcs : mpi_tests
  exe = executable('test_' + name, srcs + test_common,
    dependencies : [insitu_static_dep, cmocka_dep], c_args : insitu_cargs)
  foreach np : [1, 2, 4]
    test(name + '_np' + np.to_string(), mpirun,
      args : ['-np', np.to_string(), '--oversubscribe', exe],
      env : render_tests.contains(name) ? render_env : test_env, timeout : 300, suite : 'mpi',
      is_parallel : false)
  endforeach
endforeach

# Fault injection (docs/reliability.md).  At one rank every allocation of
# context creation is failed in turn and the steps' allocations are sampled;
# at 2 and 4 ranks (failures on one rank, agreed by all) a fixed sample of
# each sweep runs (test_hardening.c: `light`), which keeps each run within
# the per-test budget under AddressSanitizer.  HARDEN_FULL=1 runs every point.
hardening_exe = executable('test_hardening', files('test_hardening.c') + test_common,
  dependencies : [insitu_static_dep, cmocka_dep], c_args : insitu_cargs)
foreach np : [1, 2, 4]
  test('hardening_np' + np.to_string(), mpirun,
    args : ['-np', np.to_string(), '--oversubscribe', hardening_exe],
    env : render_env, timeout : np == 1 ? 600 : 400, suite : 'mpi', is_parallel : false)
endforeach

# Hardening, second round (docs/reliability.md, "Guarantees of the second
# hardening round"): one regression test per item and the sweep families
# "disk fills then clears" and "rank-divergent input", at 1, 2 and 4 ranks.
# It renders (scenes, a movie checked with ffprobe): leak detection off.
hardening2_exe = executable('test_hardening2', files('test_hardening2.c') + test_common,
  dependencies : [insitu_static_dep, cmocka_dep], c_args : insitu_cargs)
foreach np : [1, 2, 4]
  test('hardening2_np' + np.to_string(), mpirun,
    args : ['-np', np.to_string(), '--oversubscribe', hardening2_exe],
    env : render_env, timeout : 400, suite : 'mpi', is_parallel : false)
endforeach

foreach name, cmd : py_tests
  if py_vtk.found()
    test(name, py_vtk, args : cmd, env : render_env, timeout : 300, suite : 'python',
      is_parallel : false, depends : [mock_solver_exe, insitu_render_exe])
  endif
endforeach

# Queries and triggers on the impact problem: the script runs it at 1, 2 and 4
# ranks under mpirun and compares the runs (test_triggers.py).
if py_vtk.found() and mpirun.found()
  test('triggers_mpi', py_vtk, args : [files('test_triggers.py'), mock_solver_exe.full_path()],
    env : render_env, timeout : 600, suite : ['mpi', 'python'], is_parallel : false,
    depends : [mock_solver_exe])
endif

# output.live: the mock solver's live stream against WebSocket clients (python3-websockets):
# states equal to the files, reconnection, a slow client's drops, the token, garbage
# (test_live.py; skipped, exit 77, without python3-websockets).
if py_vtk.found() and mpirun.found() and live_lws_dep.found()
  test('live', py_vtk, args : [files('test_live.py'), mock_solver_exe.full_path()],
    env : test_env, timeout : 400, suite : ['mpi', 'python'], is_parallel : false,
    depends : [mock_solver_exe])
endif

# The shared library has no undefined reference to abort/exit/assert/MPI_Abort.
test('symbols', find_program('bash'), args : [files('test_symbols.sh'), insitu_lib.get_shared_lib(), files('../insitu/insitu.h')],
  suite : 'unit')

# Adaptors: the Exodus II replay against VTK's reader (test_exodus.py); the
# Fortran and C++ examples against the mock solver, and the installed tree
# (test_bindings.sh).
if py_vtk.found() and exodus_dep.found()
  test('exodus', py_vtk, args : [files('test_exodus.py')], env : render_env, timeout : 900,
    suite : ['python', 'adaptors'], is_parallel : false, depends : [exodus_replay_exe])
endif
if have_fortran and is_variable('cxx_example_exe')
  test('bindings', find_program('sh'), args : [files('test_bindings.sh')], env : render_env,
    timeout : 600, suite : ['adaptors'], is_parallel : false,
    depends : [fortran_example_exe, cxx_example_exe, mock_solver_exe])
endif

# A recorder of the solver's own through the public interface (adaptors/checksum_recorder.c).
if mpirun.found()
  test('checksum_recorder', find_program('sh'), args : [files('test_checksum_recorder.sh'),
    checksum_recorder_exe.full_path()], env : render_env, timeout : 300, suite : ['adaptors'],
    is_parallel : false, depends : [checksum_recorder_exe])
endif

# The layers of the library depend downwards only (scripts/check_layers.py:
# includes, the symbols each object references, MPI calls only in comm/).
if py_vtk.found()
  test('layers', py_vtk, args : [files('../scripts/check_layers.py'), meson.project_build_root()],
    suite : 'unit', depends : [insitu_lib.get_static_lib()])
endif

# insitu-view (viewer/, docs/viewer.md): the server against bad requests and VTK's reader
# (test_viewer_http.py), and the page in Debian's headless chromium through playwright-core
# (test_viewer_browser.mjs; skipped, exit 77, without /usr/bin/chromium).
if is_variable('insitu_view_exe')
  if py_vtk.found() and mpirun.found()
    test('viewer_http', py_vtk, args : [files('test_viewer_http.py'), insitu_view_exe.full_path(),
      mock_solver_exe.full_path()], env : render_env, timeout : 300, suite : 'viewer',
      is_parallel : false, depends : [insitu_view_exe, mock_solver_exe])
  endif
  if is_variable('viewer_web') and mpirun.found()
    viewer_env = environment(env_vars)
    viewer_env.set('ASAN_OPTIONS', 'detect_leaks=0')
    viewer_env.set('INS_VIEWER_NPM', meson.project_build_root() / 'viewer' / 'npm')
    test('viewer_browser', node_prog, args : [files('test_viewer_browser.mjs'),
      insitu_view_exe.full_path(), mock_solver_exe.full_path()], env : viewer_env, timeout : 400,
      suite : 'viewer', is_parallel : false, depends : [insitu_view_exe, mock_solver_exe, viewer_web])
    # output.live: the page in live mode, served by a running mock solver (test_live_browser.mjs)
    if live_lws_dep.found()
      test('live_browser', node_prog, args : [files('test_live_browser.mjs'),
        mock_solver_exe.full_path(), meson.project_build_root() / 'viewer' / 'web'],
        env : viewer_env, timeout : 300, suite : 'viewer', is_parallel : false,
        depends : [mock_solver_exe, viewer_web])
    endif
  endif
endif
