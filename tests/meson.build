# Tests.  Add yours to one of the dictionaries below:
#   unit_tests : name -> sources, run once (1 process, MPI singleton)
#   mpi_tests  : name -> sources, run at 1, 2 and 4 ranks under mpirun
#   py_tests   : name -> [script, args...], run with /usr/bin/python3 (VTK readers)
# Tests link the static library, so internal.h symbols are available.
mpirun = find_program('mpirun', required : false)
test_env = environment()
test_env.set('OMPI_ALLOW_RUN_AS_ROOT', '1')
test_env.set('OMPI_ALLOW_RUN_AS_ROOT_CONFIRM', '1')
test_env.set('OMPI_MCA_rmaps_base_oversubscribe', '1')
test_env.set('OMPI_MCA_btl', 'self,vader')
test_env.set('INS_SOURCE_ROOT', meson.project_source_root())
test_env.set('INS_BUILD_ROOT', meson.project_build_root())
test_env.set('INS_SHARED_DIR', meson.project_source_root() / '..' / 'shared')

test_common = files('testutil.c')

unit_tests = {
  'colormap' : files('test_colormap.c'),
  'render' : files('test_render.c'),
  'recorder' : files('test_recorder.c'),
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
  'alloc' : files('test_alloc.c'),
  'seva' : files('test_seva.c'),
  'surface' : files('test_surface.c'),
  'config' : files('test_config.c'),
}

mpi_tests = {
  'composite' : files('test_composite.c'),
  'scene' : files('test_scene.c'),
  'vtkio' : files('test_vtkio.c'),
  'composite' : files('test_composite.c'),
  'scene' : files('test_scene.c'),
  'trace' : files('test_trace.c'),
  'volume_mpi' : files('test_volume_mpi.c'),
  'context' : files('test_context.c'),
  'acoustic' : files('test_acoustic.c', '../mock_solver/acoustic.c'),
}

py_tests = {
  'read_vtk' : [files('read_vtk.py'), '--self-test'],
  'mock_solver' : [files('test_mock_solver.py'), mock_solver_exe.full_path()],
  'volume_extracts' : [files('test_volume_extracts.py'), mock_solver_exe.full_path()],
}

foreach name, srcs : unit_tests
  exe = executable('test_' + name, srcs + test_common,
    dependencies : [insitu_static_dep, cmocka_dep], c_args : insitu_cargs)
  test(name, exe, env : test_env, timeout : 300, suite : 'unit')
endforeach

foreach name, srcs : mpi_tests
  exe = executable('test_' + name, srcs + test_common,
    dependencies : [insitu_static_dep, cmocka_dep], c_args : insitu_cargs)
  foreach np : [1, 2, 4]
    test(name + '_np' + np.to_string(), mpirun,
      args : ['-np', np.to_string(), '--oversubscribe', exe],
      env : test_env, timeout : 300, suite : 'mpi', is_parallel : false)
  endforeach
endforeach

foreach name, cmd : py_tests
  if py_vtk.found()
    test(name, py_vtk, args : cmd, env : test_env, timeout : 300, suite : 'python',
      is_parallel : false, depends : [mock_solver_exe])
  endif
endforeach

# Adaptors: the Exodus II replay against VTK's reader (test_exodus.py); the
# Fortran and C++ examples against the mock solver, and the installed tree
# (test_bindings.sh).
if py_vtk.found() and exodus_dep.found()
  test('exodus', py_vtk, args : [files('test_exodus.py')], env : test_env, timeout : 900,
    suite : ['python', 'adaptors'], is_parallel : false, depends : [exodus_replay_exe])
endif
if have_fortran and is_variable('cxx_example_exe')
  test('bindings', find_program('sh'), args : [files('test_bindings.sh')], env : test_env,
    timeout : 600, suite : ['adaptors'], is_parallel : false,
    depends : [fortran_example_exe, cxx_example_exe, mock_solver_exe])
endif
