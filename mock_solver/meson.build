mock_solver_exe = executable('mock_solver',
  files('main.c', 'mesh_gen.c', 'problems.c'),
  dependencies : [mock_adaptor_dep, m_dep],
  install : true)
