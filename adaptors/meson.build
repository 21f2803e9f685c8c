# Solver-side glue.  mock_adaptor: the mock solver's adaptor (public API only).
mock_adaptor_lib = static_library('mock_adaptor', files('mock_adaptor.c'),
  include_directories : include_directories('.'),
  dependencies : [insitu_dep])
mock_adaptor_dep = declare_dependency(link_with : mock_adaptor_lib,
  include_directories : include_directories('.'), dependencies : [insitu_dep])

# Exodus II replay (exodus_replay.c + exo_*.c): Debian's libexodusii-dev ships
# libexoIIv2c without a pkg-config file.  exo_ncheck.c calls netCDF itself
# (the layout checks), so netCDF is linked directly too.
exodus_dep = cc.find_library('exoIIv2c', has_headers : ['exodusII.h'],
  required : get_option('exodus'))
if exodus_dep.found()
  exodus_dep = declare_dependency(dependencies : [exodus_dep,
    dependency('netcdf', required : false).found() ? dependency('netcdf')
                                                   : cc.find_library('netcdf')])
endif
if exodus_dep.found()
  exodus_replay_exe = executable('exodus_replay',
    files('exodus_replay.c', 'exo_model.c', 'exo_ncheck.c'),
    dependencies : [insitu_dep, exodus_dep, m_dep],
    install : true)
endif

# Fortran 2008 binding: module `insitu` (insitu.F90) and the MPI_Comm_f2c shim
# (insitu_f.c) in libinsitu_fortran; the example is run by the test suite.
have_fortran = add_languages('fortran', required : get_option('fortran'), native : false)
if have_fortran
  # Open MPI's pkg-config file misses the directory of mpi.mod; its wrapper does not.
  mpi_fortran_dep = dependency('mpi', language : 'fortran', method : 'config-tool',
    required : get_option('fortran'))
  have_fortran = mpi_fortran_dep.found()
endif
if have_fortran
  insitu_fortran_lib = library('insitu_fortran', files('insitu.F90', 'insitu_f.c'),
    dependencies : [insitu_dep, mpi_fortran_dep],
    override_options : ['fortran_std=f2008'],
    install : true)
  insitu_fortran_dep = declare_dependency(link_with : insitu_fortran_lib,
    dependencies : [insitu_dep, mpi_fortran_dep])
  fortran_example_exe = executable('fortran_example', files('fortran_example.F90'),
    override_options : ['fortran_std=f2008'],
    dependencies : [insitu_fortran_dep])
  pkg.generate(insitu_fortran_lib, name : 'insitu-fortran',
    description : 'Fortran 2008 binding of insitu (module insitu)',
    requires : ['insitu'])
  # The compiled module goes next to insitu.h (meson writes it into the
  # library's private directory, whose name depends on the library kind).
  meson.add_install_script('sh', '-c',
    'm=$(find "$1" -name insitu.mod | head -n 1) && [ -n "$m" ] && ' +
    'install -D -m 644 "$m" "$MESON_INSTALL_DESTDIR_PREFIX/$2/insitu.mod"', 'sh',
    meson.current_build_dir(), get_option('includedir'))
endif

# C++: the public header used from C++ (extern "C"); OMPI_SKIP_MPICXX keeps
# Open MPI's deprecated C++ bindings out, so only the C MPI library is needed.
if add_languages('cpp', required : false, native : false)
  cxx_example_exe = executable('cxx_example', files('cxx_example.cpp'),
    cpp_args : ['-DOMPI_SKIP_MPICXX=1', '-DMPICH_SKIP_MPICXX=1'],
    override_options : ['cpp_std=c++17'],
    dependencies : [insitu_dep])
endif

# A recorder of the solver's own through the public recorder interface
# (ins_recorder_register): one checksum line per composited frame.
checksum_recorder_exe = executable('checksum_recorder', files('checksum_recorder.c'),
  dependencies : [insitu_dep, m_dep])
