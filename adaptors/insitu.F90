! insitu.F90 -- Fortran 2008 binding of the insitu library (module `insitu`).
!
! Every routine of insitu.h has a function of the same name here that returns
! the ins_status code (INS_OK = 0).  Conventions:
!  - The communicator is the integer handle of `use mpi` (or comm%MPI_VAL of
!    `use mpi_f08`); insitu_f.c converts it with MPI_Comm_f2c.
!  - Arrays are passed in place, never copied: the library keeps their address
!    and reads them at every ins_execute(), so declare them with TARGET (or
!    allocate them) and keep them alive until ins_context_destroy().  A
!    non-contiguous actual argument (an array section with a stride) is refused
!    with INS_ERR_ARG rather than silently copied.
!  - Coordinates are xyz(3, n_nodes), connectivity conn(nodes_per_elem, n_elems)
!    with 1-based node numbers (base 1 is the default), interleaved fields
!    data(kind, n) -- Fortran's column-major order is exactly the C layout.
!  - Block handles returned by ins_mesh_add_block are opaque: pass them back
!    unchanged.  Indices count from 1: the extract of ins_get_extract_stats,
!    the signal of ins_get_probe_frequency.
!    Side-set pairs (element, face) are passed in place and therefore keep the
!    C convention: 0-based element index within the block, face 0..5.
!  - Strings are Fortran strings; trailing blanks are dropped.
module insitu
  use, intrinsic :: iso_c_binding
  implicit none
  private

  integer(c_int), parameter, public :: INS_OK = 0, INS_ERR_ARG = 1, INS_ERR_NOMEM = 2, &
    INS_ERR_CONFIG = 3, INS_ERR_MESH = 4, INS_ERR_FIELD = 5, INS_ERR_IO = 6, INS_ERR_MPI = 7, &
    INS_ERR_STATE = 8, INS_ERR_UNSUPPORTED = 9, INS_ERR_REMOTE = 10, INS_ERR_INTERNAL = 11
  integer(c_int), parameter, public :: INS_HEX8 = 0, INS_QUAD4 = 1, INS_BEAM2 = 2
  integer(c_int), parameter, public :: INS_FLOAT32 = 0, INS_FLOAT64 = 1, INS_INT32 = 2, &
    INS_INT64 = 3, INS_UINT8 = 4
  integer(c_int), parameter, public :: INS_NODAL = 0, INS_ELEMENT = 1
  integer(c_int), parameter, public :: INS_SCALAR = 1, INS_VECTOR = 3, INS_SYMTENSOR = 6

  !> Opaque library context.
  type, public :: ins_context
    type(c_ptr) :: ptr = c_null_ptr
  end type ins_context

  !> Replaceable allocator (C function pointers), see insitu.h.
  type, bind(C), public :: ins_allocator
    type(c_funptr) :: malloc_fn = c_null_funptr
    type(c_funptr) :: realloc_fn = c_null_funptr
    type(c_funptr) :: free_fn = c_null_funptr
    type(c_ptr) :: user = c_null_ptr
  end type ins_allocator

  !> Timing and volume figures of a context (local to the calling rank).
  type, bind(C), public :: ins_stats
    integer(c_int64_t) :: steps = 0, output_steps = 0
    real(c_double) :: seconds_total = 0, seconds_setup = 0, seconds_activity = 0
    integer(c_int64_t) :: bytes_written = 0, raw_state_bytes = 0
    integer(c_int) :: n_extracts = 0
    real(c_double) :: seconds_background = 0
    integer(c_int64_t) :: triggers_fired = 0, pre_trigger_states = 0, reloads = 0
    integer(c_int64_t) :: live_states_sent = 0, live_states_dropped = 0, live_viewers = 0
    integer(c_int) :: live_port = 0
  end type ins_stats

  type, bind(C) :: c_options
    type(c_ptr) :: config_path = c_null_ptr
    type(c_ptr) :: config_text = c_null_ptr
    type(c_ptr) :: output_dir = c_null_ptr
    type(c_ptr) :: allocator = c_null_ptr
    integer(c_int) :: threads = 0
    integer(c_int) :: verbose = 0
    type(c_ptr) :: fields = c_null_ptr
  end type c_options

  !> A NUL-terminated copy of a Fortran string (kept alive by its owner).
  type :: cstring
    character(kind=c_char), allocatable :: s(:)
  end type cstring

  abstract interface
    !> Nodal field callback: write count*kind values for nodes first+1..first+count
    !> (first is a 0-based offset) into out; return 0 on success.
    function ins_nodal_fn(user, first, count, out) bind(C) result(r)
      import :: c_ptr, c_int64_t, c_double, c_int
      type(c_ptr), value :: user
      integer(c_int64_t), value :: first, count
      real(c_double) :: out(*)
      integer(c_int) :: r
    end function ins_nodal_fn
  end interface
  public :: ins_nodal_fn

  interface
    function c_status_string(st) bind(C, name='ins_status_string') result(p)
      import :: c_int, c_ptr
      integer(c_int), value :: st
      type(c_ptr) :: p
    end function
    function c_version() bind(C, name='ins_version') result(p)
      import :: c_ptr
      type(c_ptr) :: p
    end function
    function c_context_create_f(comm, path, ctx) bind(C, name='ins_context_create_f') result(st)
      import :: c_int, c_ptr
      integer(c_int), value :: comm
      type(c_ptr), value :: path
      type(c_ptr) :: ctx
      integer(c_int) :: st
    end function
    function c_context_create_ext_f(comm, opts, ctx) bind(C, name='ins_context_create_ext_f') &
        result(st)
      import :: c_int, c_ptr, c_options
      integer(c_int), value :: comm
      type(c_options), intent(in) :: opts
      type(c_ptr) :: ctx
      integer(c_int) :: st
    end function
    function c_context_destroy(ctx) bind(C, name='ins_context_destroy') result(st)
      import :: c_int, c_ptr
      type(c_ptr) :: ctx
      integer(c_int) :: st
    end function
    function c_last_error(ctx) bind(C, name='ins_last_error') result(p)
      import :: c_ptr
      type(c_ptr), value :: ctx
      type(c_ptr) :: p
    end function
    function c_mesh_set_coords(ctx, n, dtype, xyz) bind(C, name='ins_mesh_set_coords') result(st)
      import :: c_int, c_ptr, c_int64_t
      type(c_ptr), value :: ctx, xyz
      integer(c_int64_t), value :: n
      integer(c_int), value :: dtype
      integer(c_int) :: st
    end function
    function c_mesh_set_coords_strided(ctx, n, dtype, xyz, stride) &
        bind(C, name='ins_mesh_set_coords_strided') result(st)
      import :: c_int, c_ptr, c_int64_t
      type(c_ptr), value :: ctx, xyz
      integer(c_int64_t), value :: n, stride
      integer(c_int), value :: dtype
      integer(c_int) :: st
    end function
    function c_field_nodal_strided(ctx, name, kind, dtype, data, stride) &
        bind(C, name='ins_field_nodal_strided') result(st)
      import :: c_int, c_ptr, c_char, c_int64_t
      type(c_ptr), value :: ctx, data
      character(kind=c_char) :: name(*)
      integer(c_int), value :: kind, dtype
      integer(c_int64_t), value :: stride
      integer(c_int) :: st
    end function
    function c_mesh_set_coords_xyz(ctx, n, dtype, x, y, z) bind(C, name='ins_mesh_set_coords_xyz') &
        result(st)
      import :: c_int, c_ptr, c_int64_t
      type(c_ptr), value :: ctx, x, y, z
      integer(c_int64_t), value :: n
      integer(c_int), value :: dtype
      integer(c_int) :: st
    end function
    function c_mesh_set_global_node_ids(ctx, dtype, ids) &
        bind(C, name='ins_mesh_set_global_node_ids') result(st)
      import :: c_int, c_ptr
      type(c_ptr), value :: ctx, ids
      integer(c_int), value :: dtype
      integer(c_int) :: st
    end function
    function c_mesh_set_coords_static(ctx, is_static) &
        bind(C, name='ins_mesh_set_coords_static') result(st)
      import :: c_int, c_ptr
      type(c_ptr), value :: ctx
      integer(c_int), value :: is_static
      integer(c_int) :: st
    end function
    function c_mesh_add_block(ctx, id, etype, n, ctype, conn, base, block) &
        bind(C, name='ins_mesh_add_block') result(st)
      import :: c_int, c_ptr, c_int64_t
      type(c_ptr), value :: ctx, conn
      integer(c_int), value :: id, etype, ctype, base
      integer(c_int64_t), value :: n
      integer(c_int) :: block
      integer(c_int) :: st
    end function
    function c_block_set_material(ctx, block, material) bind(C, name='ins_block_set_material') &
        result(st)
      import :: c_int, c_ptr
      type(c_ptr), value :: ctx
      integer(c_int), value :: block, material
      integer(c_int) :: st
    end function
    function c_block_set_materials(ctx, block, dtype, mat) bind(C, name='ins_block_set_materials') &
        result(st)
      import :: c_int, c_ptr
      type(c_ptr), value :: ctx, mat
      integer(c_int), value :: block, dtype
      integer(c_int) :: st
    end function
    function c_block_set_global_elem_ids(ctx, block, dtype, ids) &
        bind(C, name='ins_block_set_global_elem_ids') result(st)
      import :: c_int, c_ptr
      type(c_ptr), value :: ctx, ids
      integer(c_int), value :: block, dtype
      integer(c_int) :: st
    end function
    function c_block_set_activity(ctx, block, dtype, act) bind(C, name='ins_block_set_activity') &
        result(st)
      import :: c_int, c_ptr
      type(c_ptr), value :: ctx, act
      integer(c_int), value :: block, dtype
      integer(c_int) :: st
    end function
    function c_mesh_add_side_set(ctx, name, block, n, pairs) bind(C, name='ins_mesh_add_side_set') &
        result(st)
      import :: c_int, c_ptr, c_int64_t, c_char
      type(c_ptr), value :: ctx, pairs
      character(kind=c_char) :: name(*)
      integer(c_int), value :: block
      integer(c_int64_t), value :: n
      integer(c_int) :: st
    end function
    function c_field_nodal(ctx, name, kind, dtype, data) bind(C, name='ins_field_nodal') result(st)
      import :: c_int, c_ptr, c_char
      type(c_ptr), value :: ctx, data
      character(kind=c_char) :: name(*)
      integer(c_int), value :: kind, dtype
      integer(c_int) :: st
    end function
    function c_field_nodal_components(ctx, name, kind, dtype, comps) &
        bind(C, name='ins_field_nodal_components') result(st)
      import :: c_int, c_ptr, c_char
      type(c_ptr), value :: ctx
      character(kind=c_char) :: name(*)
      integer(c_int), value :: kind, dtype
      type(c_ptr) :: comps(*)
      integer(c_int) :: st
    end function
    function c_field_element(ctx, name, block, kind, dtype, data) bind(C, name='ins_field_element') &
        result(st)
      import :: c_int, c_ptr, c_char
      type(c_ptr), value :: ctx, data
      character(kind=c_char) :: name(*)
      integer(c_int), value :: block, kind, dtype
      integer(c_int) :: st
    end function
    function c_field_nodal_callback(ctx, name, kind, fn, user) &
        bind(C, name='ins_field_nodal_callback') result(st)
      import :: c_int, c_ptr, c_char, c_funptr
      type(c_ptr), value :: ctx, user
      character(kind=c_char) :: name(*)
      integer(c_int), value :: kind
      type(c_funptr), value :: fn
      integer(c_int) :: st
    end function
    function c_execute(ctx, step, time) bind(C, name='ins_execute') result(st)
      import :: c_int, c_ptr, c_int64_t, c_double
      type(c_ptr), value :: ctx
      integer(c_int64_t), value :: step
      real(c_double), value :: time
      integer(c_int) :: st
    end function
    function c_context_reconfigure(ctx, text) bind(C, name='ins_context_reconfigure') result(st)
      import :: c_int, c_ptr, c_char
      type(c_ptr), value :: ctx
      character(kind=c_char), dimension(*) :: text
      integer(c_int) :: st
    end function
    function c_get_stats(ctx, stats) bind(C, name='ins_get_stats') result(st)
      import :: c_int, c_ptr, ins_stats
      type(c_ptr), value :: ctx
      type(ins_stats) :: stats
      integer(c_int) :: st
    end function
    function c_get_extract_stats(ctx, index, name, seconds, bytes, cells) &
        bind(C, name='ins_get_extract_stats') result(st)
      import :: c_int, c_ptr, c_int64_t, c_double
      type(c_ptr), value :: ctx
      integer(c_int), value :: index
      type(c_ptr) :: name
      real(c_double) :: seconds
      integer(c_int64_t) :: bytes, cells
      integer(c_int) :: st
    end function
    function c_get_probe_frequency(ctx, probe_set, index, hz) &
        bind(C, name='ins_get_probe_frequency') result(st)
      import :: c_int, c_ptr, c_char, c_double
      type(c_ptr), value :: ctx
      character(kind=c_char) :: probe_set(*)
      integer(c_int), value :: index
      real(c_double) :: hz
      integer(c_int) :: st
    end function
    function c_strlen(s) bind(C, name='strlen') result(n)
      import :: c_ptr, c_size_t
      type(c_ptr), value :: s
      integer(c_size_t) :: n
    end function
  end interface

  public :: ins_status_string, ins_version, ins_context_create, ins_context_create_ext
  public :: ins_context_destroy, ins_last_error, ins_block_set_material
  public :: ins_context_reconfigure
  public :: ins_field_nodal_components, ins_field_nodal_callback, ins_get_stats
  public :: ins_get_extract_stats, ins_get_probe_frequency

  interface ins_mesh_set_coords
    module procedure coords_f64_2, coords_f32_2, coords_f64_1, coords_f32_1
  end interface
  interface ins_mesh_set_coords_xyz
    module procedure coords_xyz_f64, coords_xyz_f32
  end interface
  interface ins_mesh_set_global_node_ids
    module procedure gnode_i32, gnode_i64
  end interface
  interface ins_mesh_add_block
    module procedure add_block_i32, add_block_i64
  end interface
  interface ins_block_set_materials
    module procedure materials_i32, materials_i64
  end interface
  interface ins_block_set_global_elem_ids
    module procedure gelem_i32, gelem_i64
  end interface
  interface ins_block_set_activity
    module procedure act_i8, act_bool, act_i32, act_i64, act_f64
  end interface
  interface ins_mesh_add_side_set
    module procedure side_set_i64
  end interface
  interface ins_field_nodal
    module procedure nodal_f64_1, nodal_f64_2, nodal_f32_1, nodal_f32_2
  end interface
  !> Views with any stride: array sections read in place, e.g. rows of a
  !> state(7, n_nodes) array holding x, y, z, u, v, w, T per node
  !> (state(1:3, :) as coordinates, state(4:6, :) as a vector field,
  !> state(7, :) as a scalar), or a component of an array of derived types
  !> (nodes%p).  A rank-2 section (kind, n_nodes) must have the components of a
  !> node next to each other; a rank-1 section gives the first component of
  !> each node, the others following it in memory.
  interface ins_field_nodal_strided
    module procedure nodal_strided_f64_1, nodal_strided_f64_2, nodal_strided_f32_1, &
      nodal_strided_f32_2
  end interface
  interface ins_mesh_set_coords_strided
    module procedure coords_strided_f64_2, coords_strided_f32_2
  end interface
  interface ins_field_element
    module procedure elem_f64_1, elem_f64_2, elem_f32_1, elem_f32_2
  end interface
  interface ins_execute
    module procedure execute_i64, execute_i32
  end interface
  public :: ins_mesh_set_coords, ins_mesh_set_coords_xyz, ins_mesh_set_global_node_ids
  public :: ins_mesh_add_block, ins_block_set_materials, ins_block_set_global_elem_ids
  public :: ins_block_set_activity, ins_mesh_add_side_set, ins_field_nodal, ins_field_element
  public :: ins_execute, ins_mesh_set_coords_static
  public :: ins_field_nodal_strided, ins_mesh_set_coords_strided

  ! Message of the last failure detected on the Fortran side (a non-contiguous
  ! array, a connectivity array of the wrong shape), returned by ins_last_error.
  character(len=256), save :: f_error = ''
  type(c_ptr), save :: f_error_ctx = c_null_ptr
  ! Address handed to the library for empty arrays.
  real(c_double), target, save :: empty_target(1) = 0

contains

  ! ----------------------------------------------------------------- helpers

  function to_c(s) result(c)
    character(*), intent(in) :: s
    character(kind=c_char, len=:), allocatable :: c
    c = trim(s) // c_null_char
  end function to_c

  subroutine keep_cstring(s, cs)
    character(*), intent(in) :: s
    type(cstring), intent(out) :: cs
    integer :: i, n
    n = len_trim(s)
    allocate(cs%s(n + 1))
    do i = 1, n
      cs%s(i) = s(i:i)
    end do
    cs%s(n + 1) = c_null_char
  end subroutine keep_cstring

  function from_c(p) result(s)
    type(c_ptr), intent(in) :: p
    character(len=:), allocatable :: s
    character(kind=c_char), pointer :: chars(:)
    integer :: i, n
    if (.not. c_associated(p)) then
      s = ''
      return
    end if
    n = int(c_strlen(p))
    call c_f_pointer(p, chars, [n])
    allocate(character(len=n) :: s)
    do i = 1, n
      s(i:i) = chars(i)
    end do
  end function from_c

  !> Address of an array that holds n items of bsize bytes from `first` to
  !> `last`, or C NULL (with a Fortran-side message) when it is not contiguous.
  function checked(ctx, first, last, n, bsize, what) result(p)
    type(ins_context), intent(in) :: ctx
    type(c_ptr), intent(in) :: first, last
    integer(c_int64_t), intent(in) :: n
    integer, intent(in) :: bsize
    character(*), intent(in) :: what
    type(c_ptr) :: p
    integer(c_intptr_t) :: a, b
    f_error = ''
    if (n == 0) then
      p = c_loc(empty_target)
      return
    end if
    a = transfer(first, a)
    b = transfer(last, b)
    if (b - a /= (n - 1) * int(bsize, c_intptr_t)) then
      f_error = what // ': the array is not contiguous (pass a whole array or a contiguous section)'
      f_error_ctx = ctx%ptr
      p = c_null_ptr
    else
      p = first
    end if
  end function checked

  !> Address and byte stride of a section of n items whose first item starts
  !> at `first`, whose second starts at `second` (unused when n < 2) and whose
  !> first item's last component is at `last`, kind components of bsize bytes:
  !> C NULL (with a Fortran-side message) when the components of an item are
  !> not next to each other.
  function strided(ctx, first, second, last, n, kind, bsize, what, stride) result(p)
    type(ins_context), intent(in) :: ctx
    type(c_ptr), intent(in) :: first, second, last
    integer(c_int64_t), intent(in) :: n
    integer, intent(in) :: kind, bsize
    character(*), intent(in) :: what
    integer(c_int64_t), intent(out) :: stride
    type(c_ptr) :: p
    integer(c_intptr_t) :: a, b, c
    f_error = ''
    stride = 0
    if (n == 0) then
      p = c_loc(empty_target)
      return
    end if
    a = transfer(first, a)
    c = transfer(last, c)
    if (c - a /= int(kind - 1, c_intptr_t) * bsize) then
      f_error = what // ': the components of a node are not next to each other'
      f_error_ctx = ctx%ptr
      p = c_null_ptr
      return
    end if
    if (n > 1) then
      b = transfer(second, b)
      stride = int(b - a, c_int64_t)
    end if
    p = first
  end function strided

  ! ----------------------------------------------------------------- context

  !> Human-readable name of a status code.
  function ins_status_string(status) result(s)
    integer(c_int), intent(in) :: status
    character(len=:), allocatable :: s
    s = from_c(c_status_string(status))
  end function ins_status_string

  function ins_version() result(s)
    character(len=:), allocatable :: s
    s = from_c(c_version())
  end function ins_version

  !> Collective.  config_path = '' creates a context without a config.
  function ins_context_create(comm, config_path, ctx) result(st)
    integer, intent(in) :: comm
    character(*), intent(in) :: config_path
    type(ins_context), intent(out) :: ctx
    integer(c_int) :: st
    type(cstring), target :: path
    if (len_trim(config_path) == 0) then
      st = c_context_create_f(int(comm, c_int), c_null_ptr, ctx%ptr)
    else
      call keep_cstring(config_path, path)
      st = c_context_create_f(int(comm, c_int), c_loc(path%s), ctx%ptr)
    end if
  end function ins_context_create

  !> Collective.  Like ins_context_create with the options of ins_options;
  !> fields: names of the fields the solver will register.
  function ins_context_create_ext(comm, ctx, config_path, config_text, output_dir, threads, &
                                  verbose, fields, allocator) result(st)
    integer, intent(in) :: comm
    type(ins_context), intent(out) :: ctx
    character(*), intent(in), optional :: config_path, config_text, output_dir
    integer, intent(in), optional :: threads, verbose
    character(*), intent(in), optional :: fields(:)
    type(ins_allocator), intent(in), target, optional :: allocator
    integer(c_int) :: st
    type(c_options) :: o
    type(cstring), target :: path, text, dir
    type(cstring), allocatable, target :: names(:)
    type(c_ptr), allocatable, target :: name_ptrs(:)
    integer :: i
    if (present(config_path)) then
      call keep_cstring(config_path, path)
      o%config_path = c_loc(path%s)
    end if
    if (present(config_text)) then
      call keep_cstring(config_text, text)
      o%config_text = c_loc(text%s)
    end if
    if (present(output_dir)) then
      call keep_cstring(output_dir, dir)
      o%output_dir = c_loc(dir%s)
    end if
    if (present(allocator)) o%allocator = c_loc(allocator)
    if (present(threads)) o%threads = int(threads, c_int)
    if (present(verbose)) o%verbose = int(verbose, c_int)
    if (present(fields)) then
      allocate(names(size(fields)), name_ptrs(size(fields) + 1))
      do i = 1, size(fields)
        call keep_cstring(fields(i), names(i))
        name_ptrs(i) = c_loc(names(i)%s)
      end do
      name_ptrs(size(fields) + 1) = c_null_ptr
      o%fields = c_loc(name_ptrs)
    end if
    st = c_context_create_ext_f(int(comm, c_int), o, ctx%ptr)
  end function ins_context_create_ext

  !> Collective.  Finish outputs, free everything, reset ctx.
  function ins_context_destroy(ctx) result(st)
    type(ins_context), intent(inout) :: ctx
    integer(c_int) :: st
    if (c_associated(f_error_ctx, ctx%ptr)) f_error = ''
    st = c_context_destroy(ctx%ptr)
    ctx%ptr = c_null_ptr
  end function ins_context_destroy

  !> Replace the config during the run (collective; insitu.h).
  function ins_context_reconfigure(ctx, text) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: text
    integer(c_int) :: st
    st = c_context_reconfigure(ctx%ptr, to_c(text))
  end function ins_context_reconfigure

  !> Message of the last failure on this context ('' if none).
  function ins_last_error(ctx) result(s)
    type(ins_context), intent(in) :: ctx
    character(len=:), allocatable :: s
    if (len_trim(f_error) > 0 .and. c_associated(f_error_ctx, ctx%ptr)) then
      s = trim(f_error)
    else
      s = from_c(c_last_error(ctx%ptr))
    end if
  end function ins_last_error

  ! ----------------------------------------------------------------- mesh

  ! The procedures that take real arrays, once per kind (insitu_real.inc).
#define RK c_double
#define BS 8
#define DT INS_FLOAT64
#define COORDS_2 coords_f64_2
#define COORDS_1 coords_f64_1
#define VEC_REAL vec_f64
#define COORDS_STRIDED_2 coords_strided_f64_2
#define NODAL_STRIDED_1 nodal_strided_f64_1
#define NODAL_STRIDED_2 nodal_strided_f64_2
#define COORDS_XYZ coords_xyz_f64
#define NODAL_1 nodal_f64_1
#define NODAL_2 nodal_f64_2
#define ELEM_1 elem_f64_1
#define ELEM_2 elem_f64_2
#include "insitu_real.inc"
#define RK c_float
#define BS 4
#define DT INS_FLOAT32
#define COORDS_2 coords_f32_2
#define COORDS_1 coords_f32_1
#define VEC_REAL vec_f32
#define COORDS_STRIDED_2 coords_strided_f32_2
#define NODAL_STRIDED_1 nodal_strided_f32_1
#define NODAL_STRIDED_2 nodal_strided_f32_2
#define COORDS_XYZ coords_xyz_f32
#define NODAL_1 nodal_f32_1
#define NODAL_2 nodal_f32_2
#define ELEM_1 elem_f32_1
#define ELEM_2 elem_f32_2
#include "insitu_real.inc"

  function vec_i32(ctx, a, what) result(p)
    type(ins_context), intent(in) :: ctx
    integer(c_int32_t), intent(in), target :: a(:)
    character(*), intent(in) :: what
    type(c_ptr) :: p
    if (size(a) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 4, what)
    else
      p = checked(ctx, c_loc(a(1)), c_loc(a(size(a))), size(a, kind=c_int64_t), 4, what)
    end if
  end function vec_i32

  function vec_i64(ctx, a, what) result(p)
    type(ins_context), intent(in) :: ctx
    integer(c_int64_t), intent(in), target :: a(:)
    character(*), intent(in) :: what
    type(c_ptr) :: p
    if (size(a) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 8, what)
    else
      p = checked(ctx, c_loc(a(1)), c_loc(a(size(a))), size(a, kind=c_int64_t), 8, what)
    end if
  end function vec_i64

  function gnode_i32(ctx, ids) result(st)
    type(ins_context), intent(in) :: ctx
    integer(c_int32_t), intent(in), target :: ids(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i32(ctx, ids, 'ins_mesh_set_global_node_ids')
    if (c_associated(p)) st = c_mesh_set_global_node_ids(ctx%ptr, INS_INT32, p)
  end function gnode_i32

  function gnode_i64(ctx, ids) result(st)
    type(ins_context), intent(in) :: ctx
    integer(c_int64_t), intent(in), target :: ids(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i64(ctx, ids, 'ins_mesh_set_global_node_ids')
    if (c_associated(p)) st = c_mesh_set_global_node_ids(ctx%ptr, INS_INT64, p)
  end function gnode_i64

  !> Not collective.  Declare that the node coordinates never move after the
  !> first step (a fixed mesh): the library may cache coordinate-only geometry.
  function ins_mesh_set_coords_static(ctx, is_static) result(st)
    type(ins_context), intent(in) :: ctx
    logical, intent(in) :: is_static
    integer(c_int) :: st
    integer(c_int) :: flag
    f_error = ''
    flag = 0
    if (is_static) flag = 1
    st = c_mesh_set_coords_static(ctx%ptr, flag)
  end function ins_mesh_set_coords_static

  integer function npe_of(etype)
    integer, intent(in) :: etype
    select case (etype)
    case (INS_HEX8)
      npe_of = 8
    case (INS_QUAD4)
      npe_of = 4
    case (INS_BEAM2)
      npe_of = 2
    case default
      npe_of = 0
    end select
  end function npe_of

  !> conn(nodes_per_elem, n_elems), 1-based unless base = 0.
  function add_block_i32(ctx, block_id, elem_type, conn, block, base) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block_id, elem_type
    integer(c_int32_t), intent(in), target :: conn(:, :)
    integer, intent(out) :: block
    integer, intent(in), optional :: base
    integer(c_int) :: st, b, cbase
    type(c_ptr) :: p
    st = INS_ERR_ARG
    block = -1
    cbase = 1
    if (present(base)) cbase = int(base, c_int)
    if (npe_of(elem_type) /= 0 .and. size(conn, 1) /= npe_of(elem_type)) then
      f_error = 'ins_mesh_add_block: conn must be dimensioned (nodes_per_elem, n_elems)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (size(conn) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 4, 'ins_mesh_add_block')
    else
      p = checked(ctx, c_loc(conn(1, 1)), c_loc(conn(size(conn, 1), size(conn, 2))), &
                  size(conn, kind=c_int64_t), 4, 'ins_mesh_add_block')
    end if
    if (.not. c_associated(p)) return
    st = c_mesh_add_block(ctx%ptr, int(block_id, c_int), int(elem_type, c_int), &
                          size(conn, 2, kind=c_int64_t), INS_INT32, p, cbase, b)
    if (st == INS_OK) block = b
  end function add_block_i32

  function add_block_i64(ctx, block_id, elem_type, conn, block, base) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block_id, elem_type
    integer(c_int64_t), intent(in), target :: conn(:, :)
    integer, intent(out) :: block
    integer, intent(in), optional :: base
    integer(c_int) :: st, b, cbase
    type(c_ptr) :: p
    st = INS_ERR_ARG
    block = -1
    cbase = 1
    if (present(base)) cbase = int(base, c_int)
    if (npe_of(elem_type) /= 0 .and. size(conn, 1) /= npe_of(elem_type)) then
      f_error = 'ins_mesh_add_block: conn must be dimensioned (nodes_per_elem, n_elems)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (size(conn) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 8, 'ins_mesh_add_block')
    else
      p = checked(ctx, c_loc(conn(1, 1)), c_loc(conn(size(conn, 1), size(conn, 2))), &
                  size(conn, kind=c_int64_t), 8, 'ins_mesh_add_block')
    end if
    if (.not. c_associated(p)) return
    st = c_mesh_add_block(ctx%ptr, int(block_id, c_int), int(elem_type, c_int), &
                          size(conn, 2, kind=c_int64_t), INS_INT64, p, cbase, b)
    if (st == INS_OK) block = b
  end function add_block_i64

  function ins_block_set_material(ctx, block, material) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block, material
    integer(c_int) :: st
    st = c_block_set_material(ctx%ptr, int(block, c_int), int(material, c_int))
  end function ins_block_set_material

  function materials_i32(ctx, block, mat) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int32_t), intent(in), target :: mat(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i32(ctx, mat, 'ins_block_set_materials')
    if (c_associated(p)) st = c_block_set_materials(ctx%ptr, int(block, c_int), INS_INT32, p)
  end function materials_i32

  function materials_i64(ctx, block, mat) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int64_t), intent(in), target :: mat(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i64(ctx, mat, 'ins_block_set_materials')
    if (c_associated(p)) st = c_block_set_materials(ctx%ptr, int(block, c_int), INS_INT64, p)
  end function materials_i64

  function gelem_i32(ctx, block, ids) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int32_t), intent(in), target :: ids(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i32(ctx, ids, 'ins_block_set_global_elem_ids')
    if (c_associated(p)) st = c_block_set_global_elem_ids(ctx%ptr, int(block, c_int), INS_INT32, p)
  end function gelem_i32

  function gelem_i64(ctx, block, ids) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int64_t), intent(in), target :: ids(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i64(ctx, ids, 'ins_block_set_global_elem_ids')
    if (c_associated(p)) st = c_block_set_global_elem_ids(ctx%ptr, int(block, c_int), INS_INT64, p)
  end function gelem_i64

  !> Activity as bytes (0 failed, nonzero active).
  function act_i8(ctx, block, act) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int8_t), intent(in), target :: act(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    if (size(act) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 1, 'ins_block_set_activity')
    else
      p = checked(ctx, c_loc(act(1)), c_loc(act(size(act))), size(act, kind=c_int64_t), 1, &
                  'ins_block_set_activity')
    end if
    if (c_associated(p)) st = c_block_set_activity(ctx%ptr, int(block, c_int), INS_UINT8, p)
  end function act_i8

  !> Activity as logical(c_bool): .true. = active (one byte, read as INS_UINT8).
  function act_bool(ctx, block, act) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    logical(c_bool), intent(in), target :: act(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    if (size(act) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 1, 'ins_block_set_activity')
    else
      p = checked(ctx, c_loc(act(1)), c_loc(act(size(act))), size(act, kind=c_int64_t), 1, &
                  'ins_block_set_activity')
    end if
    if (c_associated(p)) st = c_block_set_activity(ctx%ptr, int(block, c_int), INS_UINT8, p)
  end function act_bool

  function act_i32(ctx, block, act) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int32_t), intent(in), target :: act(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i32(ctx, act, 'ins_block_set_activity')
    if (c_associated(p)) st = c_block_set_activity(ctx%ptr, int(block, c_int), INS_INT32, p)
  end function act_i32

  function act_i64(ctx, block, act) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    integer(c_int64_t), intent(in), target :: act(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_i64(ctx, act, 'ins_block_set_activity')
    if (c_associated(p)) st = c_block_set_activity(ctx%ptr, int(block, c_int), INS_INT64, p)
  end function act_i64

  function act_f64(ctx, block, act) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: block
    real(c_double), intent(in), target :: act(:)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    p = vec_f64(ctx, act, 'ins_block_set_activity')
    if (c_associated(p)) st = c_block_set_activity(ctx%ptr, int(block, c_int), INS_FLOAT64, p)
  end function act_f64

  !> pairs(2, n): (element index within the block, face 0..5), both 0-based.
  function side_set_i64(ctx, name, block, pairs) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: block
    integer(c_int64_t), intent(in), target :: pairs(:, :)
    integer(c_int) :: st
    type(c_ptr) :: p
    st = INS_ERR_ARG
    if (size(pairs, 1) /= 2) then
      f_error = 'ins_mesh_add_side_set: pairs must be dimensioned (2, n)'
      f_error_ctx = ctx%ptr
      return
    end if
    if (size(pairs) == 0) then
      p = checked(ctx, c_null_ptr, c_null_ptr, 0_c_int64_t, 8, 'ins_mesh_add_side_set')
    else
      p = checked(ctx, c_loc(pairs(1, 1)), c_loc(pairs(2, size(pairs, 2))), &
                  size(pairs, kind=c_int64_t), 8, 'ins_mesh_add_side_set')
    end if
    if (c_associated(p)) st = c_mesh_add_side_set(ctx%ptr, to_c(name), int(block, c_int), &
                                                  size(pairs, 2, kind=c_int64_t), p)
  end function side_set_i64

  ! ----------------------------------------------------------------- fields

  !> One array per component: components(kind) = c_loc(x), c_loc(y), ...; dtype
  !> INS_FLOAT32 or INS_FLOAT64.  The arrays must be contiguous and TARGET.
  function ins_field_nodal_components(ctx, name, kind, dtype, components) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: kind, dtype
    type(c_ptr), intent(in) :: components(:)
    integer(c_int) :: st
    type(c_ptr) :: comps(6)
    st = INS_ERR_ARG
    if (size(components) /= kind .or. kind > 6) then
      f_error = 'ins_field_nodal_components ' // trim(name) // ': need kind component pointers'
      f_error_ctx = ctx%ptr
      return
    end if
    f_error = ''
    comps = c_null_ptr
    comps(1:kind) = components
    st = c_field_nodal_components(ctx%ptr, to_c(name), int(kind, c_int), int(dtype, c_int), comps)
  end function ins_field_nodal_components

  !> A nodal field computed on demand by fn (a bind(C) function, see ins_nodal_fn).
  function ins_field_nodal_callback(ctx, name, kind, fn, user) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: name
    integer, intent(in) :: kind
    procedure(ins_nodal_fn) :: fn
    type(c_ptr), intent(in), optional :: user
    integer(c_int) :: st
    type(c_ptr) :: u
    f_error = ''
    u = c_null_ptr
    if (present(user)) u = user
    st = c_field_nodal_callback(ctx%ptr, to_c(name), int(kind, c_int), c_funloc(fn), u)
  end function ins_field_nodal_callback

  ! ----------------------------------------------------------------- execution

  !> Collective.  Run the co-processing of one solver step.
  function execute_i64(ctx, step, time) result(st)
    type(ins_context), intent(in) :: ctx
    integer(c_int64_t), intent(in) :: step
    real(c_double), intent(in) :: time
    integer(c_int) :: st
    f_error = ''
    st = c_execute(ctx%ptr, step, time)
  end function execute_i64

  function execute_i32(ctx, step, time) result(st)
    type(ins_context), intent(in) :: ctx
    integer(c_int32_t), intent(in) :: step
    real(c_double), intent(in) :: time
    integer(c_int) :: st
    f_error = ''
    st = c_execute(ctx%ptr, int(step, c_int64_t), time)
  end function execute_i32

  function ins_get_stats(ctx, stats) result(st)
    type(ins_context), intent(in) :: ctx
    type(ins_stats), intent(out) :: stats
    integer(c_int) :: st
    st = c_get_stats(ctx%ptr, stats)
  end function ins_get_stats

  !> Figures of extract `index` (1-based).
  function ins_get_extract_stats(ctx, index, name, seconds, bytes, cells) result(st)
    type(ins_context), intent(in) :: ctx
    integer, intent(in) :: index
    character(len=:), allocatable, intent(out) :: name
    real(c_double), intent(out) :: seconds
    integer(c_int64_t), intent(out) :: bytes, cells
    integer(c_int) :: st
    type(c_ptr) :: p
    p = c_null_ptr
    seconds = 0
    bytes = 0
    cells = 0
    st = c_get_extract_stats(ctx%ptr, int(index - 1, c_int), p, seconds, bytes, cells)
    name = from_c(p)
  end function ins_get_extract_stats

  !> Dominant frequency of signal `index` (1-based: the CSV columns after
  !> step,time) of the probes extract `probe_set`.  Not collective.
  function ins_get_probe_frequency(ctx, probe_set, index, hz) result(st)
    type(ins_context), intent(in) :: ctx
    character(*), intent(in) :: probe_set
    integer, intent(in) :: index
    real(c_double), intent(out) :: hz
    integer(c_int) :: st
    f_error = ''
    hz = 0
    st = c_get_probe_frequency(ctx%ptr, to_c(probe_set), int(index - 1, c_int), hz)
  end function ins_get_probe_frequency

end module insitu
