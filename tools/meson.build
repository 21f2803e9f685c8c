# insitu-render (tools/insitu_render.c): the scenes of a config re-rendered
# from an extract database after the run, with the library's own renderer,
# compositing, in-betweening and recorders (render/replay.c, linked from the
# static library).
insitu_render_exe = executable('insitu-render', files('insitu_render.c'),
  dependencies : [insitu_static_dep], c_args : insitu_cargs, install : true)
