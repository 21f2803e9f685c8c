# insitu-view (docs/viewer.md): the HTTP server (libwebsockets) and the page
# (viewer/web, bundled from npm packages at build time).
lws_dep = dependency('libwebsockets', required : get_option('viewer'))
expat_dep = dependency('expat', required : get_option('viewer'))
if lws_dep.found() and expat_dep.found()
  viewer_route_src = files('ivroute.c')
  viewer_inc = include_directories('.')
  ivhttp_lib = static_library('ivhttp', files('ivroute.c', 'ivhttp.c', 'dbindex.c'),
    dependencies : [lws_dep, expat_dep, dependency('threads')])
  ivhttp_dep = declare_dependency(link_with : ivhttp_lib, include_directories : viewer_inc,
    dependencies : [lws_dep, expat_dep, dependency('threads')])
  insitu_view_exe = executable('insitu-view', files('main.c'),
    dependencies : [ivhttp_dep], install : true)
  subdir('web')
endif
