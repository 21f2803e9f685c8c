# The page: three.js and fflate from the npm registry (package-lock.json), bundled by esbuild
# into index.html + app.js + app.css, installed beside the program's data
# (<datadir>/insitu/viewer), where insitu-view finds it (../share/insitu/viewer from its bin/).
npm_prog = find_program('npm', required : get_option('viewer'))
node_prog = find_program('node', required : get_option('viewer'))
if npm_prog.found() and node_prog.found()
  viewer_web = custom_target('viewer_web',
    input : files('package.json', 'package-lock.json', 'build.mjs', 'src/main.js',
                  'src/vtp.js', 'src/colormap.js', 'src/geom.js', 'src/closure.js', 'src/worker.js', 'src/index.html',
                  'src/app.css'),
    output : ['index.html', 'app.js', 'app.css', 'worker.js'],
    command : [find_program('sh'), files('build.sh'), meson.current_source_dir(), '@OUTDIR@'],
    build_by_default : true,
    install : true,
    install_dir : get_option('datadir') / 'insitu' / 'viewer')
endif
