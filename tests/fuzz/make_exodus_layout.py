#!/usr/bin/python3
"""Write the Exodus II files of tests/fuzz/regress_exodus/layout_*.e: small,
well-sized netCDF classic files (one HEX8, two steps) whose layout disagrees
with their own header.  Debian's Exodus library (6.02) trusts the header and
wrote past its buffers on most of them, before exo_nc_check_layout()
(adaptors/exo_ncheck.c) refused them.  Found by reading the library's calls,
not by the fuzzer (a mutation that keeps a netCDF file's size consistent with
its header while changing a variable's shape is unlikely).

  layout_long_type.e         element type attribute of 404 characters, read
                             into 33 bytes by ex_get_block: stack overflow
  layout_att_file_size.e,    a global attribute read into one int, with 300
  layout_att_word_size.e,    values (file_size, floating_point_word_size,
  layout_att_name_length.e   maximum_name_length): stack smashing in ex_open
  layout_att_version.e       version (one float) with 300 values: SEGV
  layout_coord_big.e         coordx of 64 values, num_nodes 8, read whole by
                             ex_get_coord: heap overflow
  layout_ids_big.e           eb_prop1 of 64 values, num_el_blk 1 (ex_get_ids): heap overflow
  layout_status_big.e        eb_status of 64 values (ex_id_lkup): heap overflow
  layout_tab_big.e           elem_var_tab of 64 x 1 (ex_get_truth_table): heap overflow
  layout_time_2d.e           time_whole of time_step x 64 (ex_get_all_times): heap overflow
  layout_att_api_version.e,  api_version with 300 values, vals_nod_var1 and
  layout_nodvar_3d.e,        connect1 of 3 dimensions (read with 2-entry
  layout_conn3.e             start/count arrays): no crash seen, refused as
                             well (same class)
  layout_open_version_1.e    version 1.0: ex_open fails without closing the
                             netCDF file (a descriptor and its memory lost per
                             open; the fuzzer found the same with a damaged
                             version attribute, ex_open_no_version_leak.e)
  counts_huge_nodes.e        2^28 nodes in the header, no coordinates: refused by
                             the count check (huge_unused_counts.e now stops at
                             the layout check)
  counts_truth_table.e       64 element blocks (63 empty) and 64 element variables
                             without a truth table in a 4 kB file: the table
                             (64 x 64) is more than the file could hold,
                             refused before it is made

    /usr/bin/python3 tests/fuzz/make_exodus_layout.py tests/fuzz/regress_exodus
"""
import os
import sys

import numpy as np
from scipy.io import netcdf_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import make_exodus_seeds as M  # noqa: E402


def one_hex(path, coord_dim="num_nodes", ids_dim="num_el_blk", status_dim="num_el_blk",
            time_dims=("time_step",), nodvar_dims=("time_step", "num_nodes"),
            tab_dims=("num_el_blk", "num_elem_var"), conn_dims=("num_el_in_blk1", "num_nod_per_el1"),
            elem_type="HEX8", att=None):
    """One HEX8, 8 nodes, a nodal and an element variable, 2 steps; CDF-1."""
    xyz, conn = M.hex_box(1)
    f = netcdf_file(path, "w", version=1)
    M.common(f, "layout", 3, len(xyz), 1, 1)
    if att:
        setattr(f, att[0], att[1])
    f.createDimension("big", 64)
    if time_dims != ("time_step",):
        del f.variables["time_whole"]
        f.createVariable("time_whole", "d", time_dims)
    for c, nm in enumerate("xyz"):
        v = f.createVariable("coord" + nm, "d", (coord_dim,))
        v[:] = 0.0
        v[: len(xyz)] = xyz[:, c]
    f.createVariable("coor_names", "c", ("num_dim", "len_name"))[:] = M.chars(list("xyz"))
    f.createVariable("eb_status", "i", (status_dim,))[:] = 1
    pr = f.createVariable("eb_prop1", "i", (ids_dim,))
    pr.name = "ID"
    pr[:] = 1
    f.createDimension("num_el_in_blk1", 1)
    f.createDimension("num_nod_per_el1", 8)
    v = f.createVariable("connect1", "i", conn_dims)
    v.elem_type = elem_type
    v[:] = conn if len(conn_dims) == 2 else 1
    f.createDimension("num_nod_var", 1)
    f.createVariable("name_nod_var", "c", ("num_nod_var", "len_name"))[:] = M.chars(["temp"])
    f.createDimension("num_elem_var", 1)
    f.createVariable("name_elem_var", "c", ("num_elem_var", "len_name"))[:] = M.chars(["p"])
    f.createVariable("elem_var_tab", "i", tab_dims)[:] = 1
    a = f.createVariable("vals_nod_var1", "d", nodvar_dims)
    b = f.createVariable("vals_elem_var1eb1", "d", ("time_step", "num_el_in_blk1"))
    t = f.variables["time_whole"]
    for s in range(2):
        t[s] = s
        a[s] = 1.0 + s
        b[s] = 2.0 + s
    f.close()


def truth_table(path, nblk=64, nev=64):
    """One HEX8 block and nblk - 1 empty (NULL) ones, nev element variables,
    no elem_var_tab."""
    xyz, conn = M.hex_box(1)
    f = netcdf_file(path, "w", version=1)
    M.common(f, "truth", 3, len(xyz), 1, nblk)
    M.coords(f, xyz)
    f.createVariable("eb_status", "i", ("num_el_blk",))[:] = [1] + [0] * (nblk - 1)
    pr = f.createVariable("eb_prop1", "i", ("num_el_blk",))
    pr.name = "ID"
    pr[:] = np.arange(1, nblk + 1)
    f.createDimension("num_el_in_blk1", 1)
    f.createDimension("num_nod_per_el1", 8)
    v = f.createVariable("connect1", "i", ("num_el_in_blk1", "num_nod_per_el1"))
    v.elem_type = "HEX8"
    v[:] = conn
    f.createDimension("num_elem_var", nev)
    f.createVariable("name_elem_var", "c", ("num_elem_var", "len_name"))[:] = M.chars(
        ["e%d" % i for i in range(nev)])
    f.variables["time_whole"][0] = 0.0
    f.close()


def huge_nodes(path):
    """A header of 2^28 nodes that no variable uses (no coordinates): the
    count check of exo_model.c (huge_unused_counts.e, the input CI's fuzzer
    found, now stops at the layout check: its coordx is shorter)."""
    _, conn = M.hex_box(1)
    f = netcdf_file(path, "w", version=1)
    M.common(f, "huge", 3, 2 ** 28, 1, 1)
    f.createVariable("eb_status", "i", ("num_el_blk",))[:] = 1
    pr = f.createVariable("eb_prop1", "i", ("num_el_blk",))
    pr.name = "ID"
    pr[:] = 1
    f.createDimension("num_el_in_blk1", 1)
    f.createDimension("num_nod_per_el1", 8)
    v = f.createVariable("connect1", "i", ("num_el_in_blk1", "num_nod_per_el1"))
    v.elem_type = "HEX8"
    v[:] = conn
    f.variables["time_whole"][0] = 0.0
    f.close()


CASES = {
    "long_type": dict(elem_type="HEX8" + "X" * 400),
    "att_version": dict(att=("version", np.full(300, 5.22, dtype=np.float32))),
    "att_api_version": dict(att=("api_version", np.full(300, 5.22, dtype=np.float32))),
    "att_file_size": dict(att=("file_size", np.full(300, 1, dtype=np.int32))),
    "att_word_size": dict(att=("floating_point_word_size", np.full(300, 8, dtype=np.int32))),
    "att_name_length": dict(att=("maximum_name_length", np.full(300, 32, dtype=np.int32))),
    "open_version_1": dict(att=("version", np.float32(1.0))),
    "coord_big": dict(coord_dim="big"),
    "ids_big": dict(ids_dim="big"),
    "status_big": dict(status_dim="big"),
    "tab_big": dict(tab_dims=("big", "num_elem_var")),
    "time_2d": dict(time_dims=("time_step", "big")),
    "nodvar_3d": dict(nodvar_dims=("time_step", "num_nodes", "big")),
    "conn3": dict(conn_dims=("num_el_in_blk1", "num_nod_per_el1", "four")),
}

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "regress_exodus")
    os.makedirs(out, exist_ok=True)
    for name, kw in CASES.items():
        p = os.path.join(out, "layout_" + name + ".e")
        one_hex(p, **kw)
        print(p, os.path.getsize(p))
    p = os.path.join(out, "counts_huge_nodes.e")
    huge_nodes(p)
    print(p, os.path.getsize(p))
    p = os.path.join(out, "counts_truth_table.e")
    truth_table(p)
    print(p, os.path.getsize(p))
