# insitu-view (docs/viewer.md): the HTTP server (libwebsockets) and the page
# (viewer/web, bundled from npm packages at build time).
lws_dep = dependency('libwebsockets', required : get_option('viewer'))
expat_dep = dependency('expat', required : get_option('viewer'))
if lws_dep.found() and expat_dep.found()
  viewer_route_src = files('ivroute.c')
  viewer_inc = include_directories('.', '../insitu', '../insitu/core')
  # The listing's JSON goes through the library's text buffer (core/jbuf.c, with
  # the allocator seam and status it uses), compiled in rather than linking the library.
  ivhttp_lib = static_library('ivhttp', files('ivroute.c', 'ivhttp.c', 'dbindex.c',
      '../insitu/core/jbuf.c', '../insitu/core/alloc.c', '../insitu/core/status.c'),
    include_directories : viewer_inc,
    dependencies : [lws_dep, expat_dep, dependency('threads'),
      mpi_dep.partial_dependency(compile_args : true, includes : true)])
  ivhttp_dep = declare_dependency(link_with : ivhttp_lib, include_directories : viewer_inc,
    dependencies : [lws_dep, expat_dep, dependency('threads')])
  insitu_view_exe = executable('insitu-view', files('main.c'),
    dependencies : [ivhttp_dep], install : true)
  subdir('web')
endif
