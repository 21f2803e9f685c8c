# The library, one folder per layer (docs/architecture.md); calls go down only:
# runtime -> render -> output -> extracts -> kernels -> seva -> mesh -> comm -> core
# (scripts/check_layers.py, run by the tests).
insitu_sources = files(
  'core/alloc.c',
  'core/clock.c',
  'core/config.c',
  'core/dtype.c',
  'core/expr.c',
  'core/io.c',
  'core/jbuf.c',
  'core/log.c',
  'core/plane_clip.c',
  'core/pool.c',
  'core/polydata.c',
  'core/status.c',
  'core/threads.c',
  'core/worker.c',
  'comm/agree.c',
  'comm/exchange.c',
  'comm/mpi.c',
  'mesh/mesh.c',
  'seva/partition_match.c',
  'seva/seva.c',
  'kernels/beam_lines.c',
  'kernels/feature_edges.c',
  'kernels/hex_cut.c',
  'kernels/hex_index.c',
  'kernels/locate.c',
  'kernels/particle.c',
  'kernels/periodogram.c',
  'kernels/planar.c',
  'kernels/seam_set.c',
  'extracts/cutplane.c',
  'extracts/derive.c',
  'extracts/edges.c',
  'extracts/extract.c',
  'extracts/fields.c',
  'extracts/isosurface.c',
  'extracts/particles.c',
  'extracts/probes.c',
  'extracts/reference.c',
  'extracts/seams.c',
  'extracts/surface.c',
  'extracts/threshold.c',
  'extracts/vector_grid.c',
  'output/live.c',
  'output/series.c',
  'output/scenes_index.c',
  'output/vtp.c',
  'output/vtp_read.c',
  'render/colormap.c',
  'render/composite.c',
  'render/osmesa.c',
  'render/plot.c',
  'render/recorders/exr.c',
  'render/recorders/png.c',
  'render/recorders/recorder.c',
  'render/recorders/video.c',
  'render/replay.c',
  'render/scene.c',
  'render/scene_config.c',
  'render/text.c',
  'render/tween.c',
  'runtime/api_fields.c',
  'runtime/api_mesh.c',
  'runtime/context.c',
  'runtime/pipeline.c',
  'runtime/queries.c',
  'runtime/reload.c',
  'runtime/triggers.c',
)

insitu_deps = [mpi_dep, yaml_dep, zlib_dep, expat_dep, m_dep, omp_dep, dependency('threads')]
insitu_cargs = []
foreach d : [['osmesa', osmesa_dep], ['exr', exr_dep], ['png', png_dep], ['freetype', freetype_dep], ['libdeflate', deflate_dep]]
  if d[1].found()
    insitu_deps += d[1]
    insitu_cargs += '-DINS_HAVE_' + d[0].to_upper() + '=1'
  endif
endforeach
if live_lws_dep.found()
  # the server of insitu-view, built into the library (hidden symbols: only insitu.h is exported)
  insitu_sources += files('../viewer/ivroute.c', '../viewer/ivhttp.c')
  insitu_deps += live_lws_dep
  insitu_cargs += ['-DINS_HAVE_LWS=1',
    '-DINS_VIEWER_DATADIR="' + (get_option('prefix') / get_option('datadir') / 'insitu' / 'viewer') + '"']
endif
have_video = av_deps[0].found() and av_deps[1].found() and av_deps[2].found() and av_deps[3].found()
if have_video
  insitu_deps += av_deps
  insitu_cargs += '-DINS_HAVE_VIDEO=1'
endif

# Debug builds say where each error was recorded (file:line after the message).
if get_option('buildtype') == 'debug'
  insitu_cargs += '-DINS_DEBUG_ERRORS=1'
endif

insitu_inc = include_directories('.')
insitu_priv_inc = include_directories('.', 'core', 'comm', 'mesh', 'seva', 'kernels', 'output', 'extracts', 'render', 'render/recorders', 'runtime', '../viewer')
insitu_lib = both_libraries('insitu', insitu_sources,
  dependencies : insitu_deps,
  c_args : insitu_cargs,
  include_directories : insitu_priv_inc,
  gnu_symbol_visibility : 'hidden',
  install : true)
install_headers('insitu.h')

# Internal static library for tests (exposes the internal symbols).
insitu_dep = declare_dependency(link_with : insitu_lib.get_shared_lib(),
  include_directories : insitu_inc, dependencies : [mpi_dep])
insitu_static_dep = declare_dependency(link_with : insitu_lib.get_static_lib(),
  include_directories : insitu_priv_inc, dependencies : insitu_deps)

pkg = import('pkgconfig')
pkg.generate(insitu_lib.get_shared_lib(), name : 'insitu',
  description : 'In-situ co-processing library for finite-element solvers',
  requires : ['ompi-c'])
