! adaptors/insitu_real.inc -- the procedures of module insitu (insitu.F90) that take
! real arrays, written once and included once per real kind: insitu.F90 defines RK (the
! kind), BS (its bytes), DT (the library's dtype) and the procedure names before each
! #include; the names are undefined again at the end of this file.
  function COORDS_2(ctx, xyz) result(st)
    type(ins_context), intent(in) :: ctx
    real(RK), intent(in), target :: xyz(:, :)
    integer(c_int) :: st
    type(c_ptr) :: p
    integer(c_int64_t) :: n
    n = size(xyz, kind=c_int64_t)
    if (n == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, n, BS, 'ins_mesh_set_coords')
    else
      p = checked(ctx, c_loc(xyz(1, 1)), c_loc(xyz(size(xyz, 1), size(xyz, 2))), n, BS, &
                  'ins_mesh_set_coords')
    end if
    st = INS_ERR_ARG
    if (size(xyz, 1) /= 3) then
      f_error = 'ins_mesh_set_coords: xyz must be dimensioned (3, n_nodes)'
      f_error_ctx = ctx%ptr
    else if (c_associated(p)) then
      st = c_mesh_set_coords(ctx%ptr, size(xyz, 2, kind=c_int64_t), DT, p)
    end if
  end function COORDS_2

  !> Interleaved x1 y1 z1 x2 ... in a rank-1 array of 3*n_nodes values.
  function COORDS_1(ctx, xyz) result(st)
    type(ins_context), intent(in) :: ctx
    real(RK), intent(in), target :: xyz(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    p = VEC_REAL(ctx, xyz, 'ins_mesh_set_coords')
    st = INS_ERR_ARG
    if (c_associated(p)) st = c_mesh_set_coords(ctx%ptr, size(xyz, kind=c_int64_t) / 3, &
                                                DT, p)
  end function COORDS_1

  function VEC_REAL(ctx, a, what) result(p)
    type(ins_context), intent(in) :: ctx
    real(RK), intent(in), target :: a(:)
    character(*), intent(in) :: what
    type(c_ptr) :: p
    if (size(a) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, BS, what)
    else
      p = checked(ctx, c_loc(a(1)), c_loc(a(size(a))), size(a, kind=c_int64_t), BS, what)
    end if
  end function VEC_REAL

  !> Coordinates read in place from a (3, n_nodes) section, e.g. state(1:3, :).
  function COORDS_STRIDED_2(ctx, xyz) result(st)
    type(ins_context), intent(in) :: ctx
    real(RK), intent(in), target :: xyz(:, :)
    integer(c_int) :: st
    type(c_ptr) :: p
    integer(c_int64_t) :: n, stride
    st = INS_ERR_ARG
    n = size(xyz, 2, kind=c_int64_t)
    if (size(xyz, 1) /= 3) then
      f_error = 'ins_mesh_set_coords_strided: xyz must be dimensioned (3, n_nodes)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (n == 0) then
      p = strided(ctx, c_null_ptr, c_null_ptr, c_null_ptr, n, 3, BS, 'ins_mesh_set_coords_strided', stride)
    else if (n == 1) then
      p = strided(ctx, c_loc(xyz(1, 1)), c_null_ptr, c_loc(xyz(3, 1)), n, 3, BS, &
                  'ins_mesh_set_coords_strided', stride)
    else
      p = strided(ctx, c_loc(xyz(1, 1)), c_loc(xyz(1, 2)), c_loc(xyz(3, 1)), n, 3, BS, &
                  'ins_mesh_set_coords_strided', stride)
    end if
    if (c_associated(p)) st = c_mesh_set_coords_strided(ctx%ptr, n, DT, p, stride)
  end function COORDS_STRIDED_2

  !> A nodal field read in place from a rank-1 section (the first component of
  !> each node, e.g. state(7, :) or nodes%p).
  function NODAL_STRIDED_1(ctx, name, kind, data) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: kind
    real(RK), intent(in), target :: data(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    integer(c_int64_t) :: n, stride
    n = size(data, kind=c_int64_t)
    if (n == 0) then
      p = strided(ctx, c_null_ptr, c_null_ptr, c_null_ptr, n, 1, BS, 'ins_field_nodal_strided', stride)
    else if (n == 1) then
      p = strided(ctx, c_loc(data(1)), c_null_ptr, c_loc(data(1)), n, 1, BS, &
                  'ins_field_nodal_strided ' // trim(name), stride)
    else
      p = strided(ctx, c_loc(data(1)), c_loc(data(2)), c_loc(data(1)), n, 1, BS, &
                  'ins_field_nodal_strided ' // trim(name), stride)
    end if
    st = c_field_nodal_strided(ctx%ptr, to_c(name), int(kind, c_int), DT, p, stride)
  end function NODAL_STRIDED_1

  !> A nodal field read in place from a (kind, n_nodes) section, e.g. state(4:6, :).
  function NODAL_STRIDED_2(ctx, name, kind, data) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: kind
    real(RK), intent(in), target :: data(:, :)
    integer(c_int) :: st
    type(c_ptr) :: p
    integer(c_int64_t) :: n, stride
    st = INS_ERR_ARG
    n = size(data, 2, kind=c_int64_t)
    if (size(data, 1) /= kind) then
      f_error = 'ins_field_nodal_strided ' // trim(name) // ': data must be dimensioned (kind, n_nodes)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (n == 0) then
      p = strided(ctx, c_null_ptr, c_null_ptr, c_null_ptr, n, kind, BS, 'ins_field_nodal_strided', &
                  stride)
    else if (n == 1) then
      p = strided(ctx, c_loc(data(1, 1)), c_null_ptr, c_loc(data(kind, 1)), n, kind, BS, &
                  'ins_field_nodal_strided ' // trim(name), stride)
    else
      p = strided(ctx, c_loc(data(1, 1)), c_loc(data(1, 2)), c_loc(data(kind, 1)), n, kind, BS, &
                  'ins_field_nodal_strided ' // trim(name), stride)
    end if
    if (c_associated(p)) st = c_field_nodal_strided(ctx%ptr, to_c(name), int(kind, c_int), DT, &
                                                    p, stride)
  end function NODAL_STRIDED_2

  function COORDS_XYZ(ctx, x, y, z) result(st)
    type(ins_context), intent(in) :: ctx
    real(RK), intent(in), target :: x(:), y(:), z(:)
    integer(c_int) :: st
    type(c_ptr) :: px, py, pz
    st = INS_ERR_ARG
    px = VEC_REAL(ctx, x, 'ins_mesh_set_coords_xyz: x')
    if (.not. c_associated(px)) return
    py = VEC_REAL(ctx, y, 'ins_mesh_set_coords_xyz: y')
    if (.not. c_associated(py)) return
    pz = VEC_REAL(ctx, z, 'ins_mesh_set_coords_xyz: z')
    if (.not. c_associated(pz)) return
    if (size(y) /= size(x) .or. size(z) /= size(x)) then
      f_error = 'ins_mesh_set_coords_xyz: x, y and z differ in size'
      f_error_ctx = ctx%ptr
      return
    end if
    st = c_mesh_set_coords_xyz(ctx%ptr, size(x, kind=c_int64_t), DT, px, py, pz)
  end function COORDS_XYZ

  !> data(kind * n_nodes): interleaved components.
  function NODAL_1(ctx, name, kind, data) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: kind
    real(RK), intent(in), target :: data(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = VEC_REAL(ctx, data, 'ins_field_nodal ' // trim(name))
    if (c_associated(p)) st = c_field_nodal(ctx%ptr, to_c(name), int(kind, c_int), DT, p)
  end function NODAL_1

  !> data(kind, n_nodes).
  function NODAL_2(ctx, name, kind, data) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: kind
    real(RK), intent(in), target :: data(:, :)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    if (size(data, 1) /= kind) then
      f_error = 'ins_field_nodal ' // trim(name) // ': data must be dimensioned (kind, n_nodes)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (size(data) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, BS, 'ins_field_nodal')
    else
      p = checked(ctx, c_loc(data(1, 1)), c_loc(data(size(data, 1), size(data, 2))), &
                  size(data, kind=c_int64_t), BS, 'ins_field_nodal ' // trim(name))
    end if
    if (c_associated(p)) st = c_field_nodal(ctx%ptr, to_c(name), int(kind, c_int), DT, p)
  end function NODAL_2

  function ELEM_1(ctx, name, block, kind, data) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: block, kind
    real(RK), intent(in), target :: data(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = VEC_REAL(ctx, data, 'ins_field_element ' // trim(name))
    if (c_associated(p)) st = c_field_element(ctx%ptr, to_c(name), int(block, c_int), &
                                              int(kind, c_int), DT, p)
  end function ELEM_1

  function ELEM_2(ctx, name, block, kind, data) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: block, kind
    real(RK), intent(in), target :: data(:, :)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    if (size(data, 1) /= kind) then
      f_error = 'ins_field_element ' // trim(name) // ': data must be dimensioned (kind, n_elems)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (size(data) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, BS, 'ins_field_element')
    else
      p = checked(ctx, c_loc(data(1, 1)), c_loc(data(size(data, 1), size(data, 2))), &
                  size(data, kind=c_int64_t), BS, 'ins_field_element ' // trim(name))
    end if
    if (c_associated(p)) st = c_field_element(ctx%ptr, to_c(name), int(block, c_int), &
                                              int(kind, c_int), DT, p)
  end function ELEM_2
#undef RK
#undef BS
#undef DT
#undef COORDS_2
#undef COORDS_1
#undef VEC_REAL
#undef COORDS_STRIDED_2
#undef NODAL_STRIDED_1
#undef NODAL_STRIDED_2
#undef COORDS_XYZ
#undef NODAL_1
#undef NODAL_2
#undef ELEM_1
#undef ELEM_2
