/* output/vtk.h -- the extract database: .vtp pieces, .pvtp per step, .pvd series. */
#ifndef INSITU_VTK_H
#define INSITU_VTK_H

#include "extract.h"

/* Write ex->pd of every rank as .vtp files, rank 0's .pvtp and the .pvd series.
 * Collective.  With output.async the pieces and the .pvtp are queued on the
 * writer thread (a copy of ex->pd), and the step enters the .pvd once every
 * rank has written it (ins_vtk_async_poll). */
ins_status ins_vtk_write_step(ins_context ctx, ins_extract *ex);
/* Asynchronous mode: collect the finished writes of every extract, agree with
 * the other ranks which steps are complete everywhere, list those in the .pvd
 * and report a failed write (once, by the call that learns of it).  `final`:
 * wait for the writer to finish first and write the .pvd files synchronously
 * (ins_context_destroy).  Collective. */
ins_status ins_vtk_async_poll(ins_context ctx, bool final);
/* Free an extract's asynchronous state (the writer must be idle). */
void ins_vtk_async_free(ins_extract *ex);
/* The extract struct moved to another address (a reload renumbers the
 * extracts; the writer must be idle): its asynchronous state follows. */
void ins_vtk_async_moved(ins_extract *ex);
/* Kernel: one stand-alone .vtp (binary appended, optional zlib), atomically. */
ins_status ins_vtp_write(ins_err *e, const char *path, const ins_polydata *pd, bool compress,
                         int64_t *bytes);

#endif
