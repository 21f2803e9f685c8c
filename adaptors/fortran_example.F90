! fortran_example.F90 -- a small Fortran "solver" driving insitu through the
! `insitu` module: the mock solver's box problem (an NX x NY x NZ hex block on
! [0,1]^3 with the same analytic fields), split over the MPI ranks in slabs
! along z.  Arrays are Fortran's own, passed in place: coordinates xyz(3, n),
! 1-based connectivity conn(8, n), a vector field vel(3, n).
!
! `pressure` is computed on demand through a bind(C) callback
! (ins_field_nodal_callback), the other fields are arrays.
!
! usage: fortran_example NX NY NZ STEPS CONFIG OUTDIR [strided]
!   time t = step * 0.01 for step = 0 .. STEPS-1, as `mock_solver --problem box`.
!   With `strided`, the coordinates and the velocity are rows of one array
!   state(7, n) (x, y, z, u, v, w and a spare row per node) and the temperature
!   is the first row of ftemp(2, n): they are handed over as non-contiguous
!   sections (ins_mesh_set_coords_strided, ins_field_nodal_strided), read in
!   place; the extracts are the same, byte for byte.
module box_pressure
  use, intrinsic :: iso_c_binding
  implicit none
  private
  real(c_double), parameter, public :: pi = 3.14159265358979323846_c_double
  real(c_double), parameter, public :: wave_speed = 0.5_c_double
  !> Node coordinates the callback reads (the solver's array).
  real(c_double), pointer, public :: node_xyz(:, :) => null()
  public :: pressure_cb
contains
  !> p = sin(2 pi (x - c t)) cos(pi y) cos(pi z / 2) for nodes first+1..first+count;
  !> user points at the current time.
  function pressure_cb(user, first, count, out) bind(C) result(r)
    type(c_ptr), value :: user
    integer(c_int64_t), value :: first, count
    real(c_double) :: out(*)
    integer(c_int) :: r
    real(c_double), pointer :: time
    integer(c_int64_t) :: n
    real(c_double) :: x(3)
    call c_f_pointer(user, time)
    do n = 1, count
      x = node_xyz(:, first + n)
      out(n) = sin(2 * pi * (x(1) - wave_speed * time)) * cos(pi * x(2)) * cos(0.5_c_double * pi * x(3))
    end do
    r = 0
  end function pressure_cb
end module box_pressure

program fortran_example
  use, intrinsic :: iso_c_binding
  use mpi
  use insitu
  use box_pressure
  implicit none

  real(c_double), parameter :: dt = 0.01_c_double
  integer :: nx, ny, nz, nsteps, rank, nranks, ierr, k0, k1, nn, ne
  integer :: i, j, k, e, s, blk, st
  character(len=512) :: config, outdir, arg
  real(c_double), allocatable, target :: xyz(:, :), vel(:, :), cx(:), state(:, :)
  real(c_float), allocatable, target :: temperature(:), density(:), ftemp(:, :)
  logical :: use_strided
  integer(c_int32_t), allocatable, target :: conn(:, :)
  integer(c_int64_t), allocatable, target :: gnode(:), gelem(:)
  type(ins_context) :: ctx
  type(ins_stats) :: stats
  character(len=:), allocatable :: ename
  real(c_double), target :: t
  real(c_double) :: secs
  integer(c_int64_t) :: bytes, cells, total

  call MPI_Init(ierr)
  call MPI_Comm_rank(MPI_COMM_WORLD, rank, ierr)
  call MPI_Comm_size(MPI_COMM_WORLD, nranks, ierr)
  use_strided = .false.
  if (command_argument_count() == 7) then
    call get_command_argument(7, arg)
    use_strided = trim(arg) == 'strided'
  end if
  if (command_argument_count() /= 6 .and. .not. use_strided) then
    if (rank == 0) write (*, '(a)') 'usage: fortran_example NX NY NZ STEPS CONFIG OUTDIR [strided]'
    call MPI_Finalize(ierr)
    error stop 2
  end if
  call get_command_argument(1, arg)
  read (arg, *) nx
  call get_command_argument(2, arg)
  read (arg, *) ny
  call get_command_argument(3, arg)
  read (arg, *) nz
  call get_command_argument(4, arg)
  read (arg, *) nsteps
  call get_command_argument(5, config)
  call get_command_argument(6, outdir)

  ! This rank's slab: element layers k0..k1-1, node layers k0..k1.
  k0 = nz * rank / nranks
  k1 = nz * (rank + 1) / nranks
  if (k1 > k0) then
    nn = (nx + 1) * (ny + 1) * (k1 - k0 + 1)
  else
    nn = 0
  end if
  ne = nx * ny * (k1 - k0)
  allocate(xyz(3, nn), vel(3, nn), temperature(nn), gnode(nn))
  allocate(conn(8, ne), density(ne), cx(ne), gelem(ne))
  do k = k0, k1
    if (nn == 0) exit
    do j = 0, ny
      do i = 0, nx
        s = local_node(i, j, k)
        xyz(:, s) = [real(i, c_double) / nx, real(j, c_double) / ny, real(k, c_double) / nz]
        gnode(s) = (int(k, c_int64_t) * (ny + 1) + j) * (nx + 1) + i
        temperature(s) = real(300 + 50 * xyz(1, s) + 20 * xyz(2, s)**2 + 10 * xyz(3, s), c_float)
      end do
    end do
  end do
  e = 0
  do k = k0, k1 - 1
    do j = 0, ny - 1
      do i = 0, nx - 1
        e = e + 1
        conn(:, e) = [local_node(i, j, k), local_node(i + 1, j, k), local_node(i + 1, j + 1, k), &
                      local_node(i, j + 1, k), local_node(i, j, k + 1), &
                      local_node(i + 1, j, k + 1), local_node(i + 1, j + 1, k + 1), &
                      local_node(i, j + 1, k + 1)]
        gelem(e) = (int(k, c_int64_t) * ny + j) * nx + i + 1
        cx(e) = sum(xyz(1, conn(:, e))) / 8
      end do
    end do
  end do

  call check(ins_context_create_ext(MPI_COMM_WORLD, ctx, config_path=trim(config), &
                                    output_dir=trim(outdir), verbose=1, &
                                    fields=[character(len=11) :: 'pressure', 'velocity', &
                                            'temperature', 'density']), 'ins_context_create_ext')
  if (use_strided) then
    allocate(state(7, nn), ftemp(2, nn))
    state = -1
    ftemp = -1
    state(1:3, :) = xyz
    ftemp(1, :) = temperature
    call check(ins_mesh_set_coords_strided(ctx, state(1:3, :)), 'ins_mesh_set_coords_strided')
  else
    call check(ins_mesh_set_coords(ctx, xyz), 'ins_mesh_set_coords')
  end if
  call check(ins_mesh_set_global_node_ids(ctx, gnode), 'ins_mesh_set_global_node_ids')
  call check(ins_mesh_set_coords_static(ctx, .true.), 'ins_mesh_set_coords_static')
  call check(ins_mesh_add_block(ctx, 1, INS_HEX8, conn, blk), 'ins_mesh_add_block')
  call check(ins_block_set_global_elem_ids(ctx, blk, gelem), 'ins_block_set_global_elem_ids')
  node_xyz => xyz
  call check(ins_field_nodal_callback(ctx, 'pressure', INS_SCALAR, pressure_cb, c_loc(t)), &
             'ins_field_nodal_callback')
  if (use_strided) then
    call check(ins_field_nodal_strided(ctx, 'velocity', INS_VECTOR, state(4:6, :)), &
               'ins_field_nodal_strided')
    call check(ins_field_nodal_strided(ctx, 'temperature', INS_SCALAR, ftemp(1, :)), &
               'ins_field_nodal_strided')
  else
    call check(ins_field_nodal(ctx, 'velocity', INS_VECTOR, vel), 'ins_field_nodal')
    call check(ins_field_nodal(ctx, 'temperature', INS_SCALAR, temperature), 'ins_field_nodal')
  end if
  call check(ins_field_element(ctx, 'density', blk, INS_SCALAR, density), 'ins_field_element')

  do s = 0, nsteps - 1
    t = s * dt
    call advance(t)
    if (use_strided) state(4:6, :) = vel
    call check(ins_execute(ctx, int(s, c_int64_t), t), 'ins_execute')
  end do

  call check(ins_get_stats(ctx, stats), 'ins_get_stats')
  do i = 1, stats%n_extracts
    call check(ins_get_extract_stats(ctx, i, ename, secs, bytes, cells), 'ins_get_extract_stats')
    call MPI_Reduce(cells, total, 1, MPI_INTEGER8, MPI_SUM, 0, MPI_COMM_WORLD, ierr)
    if (rank == 0) write (*, '(a, a, a, i0, a)') 'extract ', ename, ': ', total, ' cells'
  end do
  call check(ins_context_destroy(ctx), 'ins_context_destroy')
  call MPI_Finalize(ierr)

contains

  integer function local_node(i, j, k)
    integer, intent(in) :: i, j, k
    local_node = ((k - k0) * (ny + 1) + j) * (nx + 1) + i + 1
  end function local_node

  subroutine advance(time)
    real(c_double), intent(in) :: time
    real(c_double) :: ph
    integer :: n
    do n = 1, nn
      ph = 2 * pi * (xyz(1, n) - wave_speed * time)
      vel(1, n) = 1 + 0.5_c_double * sin(ph)
      vel(2, n) = 0.25_c_double * cos(pi * xyz(2, n)) * sin(2 * pi * time)
      vel(3, n) = 0.1_c_double * sin(pi * xyz(3, n))
    end do
    do n = 1, ne
      density(n) = real(1000 * (1 + 0.05_c_double * sin(2 * pi * (cx(n) - wave_speed * time))), &
                        c_float)
    end do
  end subroutine advance

  subroutine check(status, what)
    integer(c_int), intent(in) :: status
    character(*), intent(in) :: what
    integer :: ie
    if (status == INS_OK) return
    write (*, '(a, a, a, a, a, a)') 'fortran_example: ', what, ': ', ins_status_string(status), &
      ': ', ins_last_error(ctx)
    st = ins_context_destroy(ctx)
    call MPI_Finalize(ie)
    error stop 1
  end subroutine check

end program fortran_example
