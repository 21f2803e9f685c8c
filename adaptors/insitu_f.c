/*
 * insitu_f.c -- the two calls of the Fortran binding (adaptors/insitu.F90)
 * that need C: Fortran passes its MPI communicator as an integer handle
 * (MPI_Fint), which only MPI_Comm_f2c turns into an MPI_Comm.  Everything
 * else binds to insitu.h directly through iso_c_binding.
 */
#include "insitu.h"

ins_status ins_context_create_f(MPI_Fint comm, const char *config_path, ins_context *ctx);
ins_status ins_context_create_ext_f(MPI_Fint comm, const ins_options *opts, ins_context *ctx);

ins_status ins_context_create_f(MPI_Fint comm, const char *config_path, ins_context *ctx) {
  return ins_context_create(MPI_Comm_f2c(comm), config_path, ctx);
}

ins_status ins_context_create_ext_f(MPI_Fint comm, const ins_options *opts, ins_context *ctx) {
  return ins_context_create_ext(MPI_Comm_f2c(comm), opts, ctx);
}
