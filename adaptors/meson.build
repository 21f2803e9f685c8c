# Solver-side glue.  mock_adaptor: the mock solver's adaptor (public API only).
mock_adaptor_lib = static_library('mock_adaptor', files('mock_adaptor.c'),
  include_directories : include_directories('.'),
  dependencies : [insitu_dep])
mock_adaptor_dep = declare_dependency(link_with : mock_adaptor_lib,
  include_directories : include_directories('.'), dependencies : [insitu_dep])
