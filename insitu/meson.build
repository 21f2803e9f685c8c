# One .c per algorithm or concern.  Add new sources to the list below.
insitu_sources = files(
  'alloc.c',
  'error.c',
  'io.c',
  'mesh.c',
  'field.c',
  'derive.c',
  'polydata.c',
  'config.c',
  'seva.c',
  'seva_mpi.c',
  'surface.c',
  'vtkio.c',
  'writer.c',
  'pipeline.c',
  'mpiwait.c',
  'extract.c',
  'context.c',
  'iso.c',
  'threshold.c',
  'edges.c',
  'locate.c',
  'vgrid.c',
  'trace.c',
  'probe.c',
  'colormap.c',
  'text.c',
  'render_osmesa.c',
  'composite.c',
  'recorder.c',
  'rec_png.c',
  'rec_exr.c',
  'rec_video.c',
  'scene.c',
)

insitu_deps = [mpi_dep, yaml_dep, zlib_dep, m_dep, omp_dep, dependency('threads')]
insitu_cargs = []
foreach d : [['osmesa', osmesa_dep], ['exr', exr_dep], ['png', png_dep], ['freetype', freetype_dep], ['libdeflate', deflate_dep]]
  if d[1].found()
    insitu_deps += d[1]
    insitu_cargs += '-DINS_HAVE_' + d[0].to_upper() + '=1'
  endif
endforeach
have_video = av_deps[0].found() and av_deps[1].found() and av_deps[2].found() and av_deps[3].found()
if have_video
  insitu_deps += av_deps
  insitu_cargs += '-DINS_HAVE_VIDEO=1'
endif

insitu_inc = include_directories('.')
insitu_lib = both_libraries('insitu', insitu_sources,
  dependencies : insitu_deps,
  c_args : insitu_cargs,
  gnu_symbol_visibility : 'default',
  install : true)
install_headers('insitu.h')

# Internal static library for tests (exposes the internal symbols).
insitu_dep = declare_dependency(link_with : insitu_lib.get_shared_lib(),
  include_directories : insitu_inc, dependencies : [mpi_dep])
insitu_static_dep = declare_dependency(link_with : insitu_lib.get_static_lib(),
  include_directories : insitu_inc, dependencies : insitu_deps)

pkg = import('pkgconfig')
pkg.generate(insitu_lib.get_shared_lib(), name : 'insitu',
  description : 'In-situ co-processing library for finite-element solvers',
  requires : ['ompi-c'])
