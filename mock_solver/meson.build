# The mock transient FE solver.  One file per problem (problem_<name>.c), listed
# in problems.c; each problem's default config is configs/<name>.yaml, compiled
# into the binary by embed_configs.py.
mock_configs = files('configs/box.yaml', 'configs/impact.yaml', 'configs/flow.yaml', 'configs/flow2d.yaml',
  'configs/acoustic.yaml')
mock_configs_c = custom_target('mock_configs',
  input : mock_configs,
  output : 'mock_configs.c',
  command : [find_program('python3'), files('embed_configs.py'), '@OUTPUT@', '@INPUT@'])
mock_solver_exe = executable('mock_solver',
  files('main.c', 'mesh_gen.c', 'problems.c', 'problem_box.c', 'problem_impact.c',
        'problem_flow.c', 'problem_acoustic.c', 'acoustic.c') + [mock_configs_c],
  dependencies : [mock_adaptor_dep, m_dep],
  install : true)
install_data(mock_configs, install_dir : get_option('datadir') / 'insitu' / 'mock_solver')
