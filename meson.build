project('insitu', 'c',
  version : '0.1.0',
  license : 'BSD-3-Clause',
  meson_version : '>= 0.63',
  default_options : ['c_std=c11', 'warning_level=2', 'buildtype=debugoptimized', 'b_ndebug=if-release'])

cc = meson.get_compiler('c')
add_project_arguments('-D_POSIX_C_SOURCE=200809L', '-D_DEFAULT_SOURCE', language : 'c')
# libFuzzer builds (scripts/fuzz.sh): every object gets the fuzzer's coverage
# instrumentation; the targets in tests/fuzz link the fuzzer's main.
if get_option('fuzzing')
  if cc.get_id() != 'clang'
    error('-Dfuzzing=true needs clang (CC=clang meson setup ...)')
  endif
  add_project_arguments('-fsanitize=fuzzer-no-link', language : 'c')
endif

mpi_dep = dependency('mpi', language : 'c')
yaml_dep = dependency('yaml-0.1')
zlib_dep = dependency('zlib')
# expat: the XML of the extract database read back by insitu-render (output/vtp_read.c)
expat_dep = dependency('expat')
m_dep = cc.find_library('m', required : false)
omp_dep = dependency('openmp', required : get_option('openmp'))

# Optional backends: each has a null fallback so the library builds without them.
osmesa_dep = dependency('osmesa', required : get_option('osmesa'))
exr_dep = dependency('OpenEXR', required : get_option('exr'))
png_dep = dependency('libpng', required : get_option('png'))
av_deps = [dependency('libavcodec', required : get_option('video')),
           dependency('libavformat', required : get_option('video')),
           dependency('libavutil', required : get_option('video')),
           dependency('libswscale', required : get_option('video'))]
freetype_dep = dependency('freetype2', required : get_option('freetype'))
deflate_dep = dependency('libdeflate', required : get_option('deflate'))
# output.live (output/live.c): the library serves the live stream through the same
# libwebsockets server code as insitu-view (viewer/ivhttp.c, viewer/ivroute.c)
live_lws_dep = dependency('libwebsockets', required : get_option('live'))
cmocka_dep = dependency('cmocka', required : get_option('tests'))

py_vtk = find_program('/usr/bin/python3', required : false)

subdir('insitu')
subdir('adaptors')
subdir('tools')
subdir('mock_solver')
subdir('viewer')
if get_option('tests').allowed()
  subdir('tests')
endif
# Fuzz targets and their plain regression drivers (tests/fuzz/meson.build).
if get_option('tests').allowed() or get_option('fuzzing')
  subdir('tests/fuzz')
endif
subdir('bench')
