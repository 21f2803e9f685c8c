#!/usr/bin/python3
"""Write the small Exodus II seed files of tests/fuzz/corpus_exodus (issue 7,
item 8) with scipy's netCDF classic writer (no netCDF C tools needed):

  hex2_steps.e   2 HEX8 in one block, 12 nodes, 3 time steps: nodal vel_x/y/z
                 and temp, element cell_death (the second element dies at step
                 3) and stress_xx_1/_2 (two integration points); node and
                 element number maps; CDF-1.
  shell_beam.e   a SHELL4 block (2 quads) and a BAR2 block (2 beams), block
                 ids 0 and 7, named, no time steps; 2-D coordinates; CDF-2.
  mixed.e        a HEX8 block and a TETRA4 block (not drawable), an element
                 variable defined on one block only (truth table), CDF-2.

    /usr/bin/python3 tests/fuzz/make_exodus_seeds.py tests/fuzz/corpus_exodus
"""
import os
import sys

import numpy as np
from scipy.io import netcdf_file

LEN = 33


def chars(names, n=LEN):
    a = np.zeros((len(names), n), dtype="S1")
    for i, s in enumerate(names):
        b = s.encode()
        a[i, : len(b)] = np.frombuffer(b, dtype="S1")
    return a


def common(f, title, ndim, nn, ne, nblk, nsteps_unlimited=True):
    f.createDimension("time_step", None)  # scipy: the unlimited dimension comes first
    f.api_version = np.float32(5.22)
    f.version = np.float32(5.22)
    f.floating_point_word_size = np.int32(8)
    f.file_size = np.int32(1)
    f.maximum_name_length = np.int32(32)
    f.title = title
    f.createDimension("len_string", LEN)
    f.createDimension("len_name", LEN)
    f.createDimension("len_line", 81)
    f.createDimension("four", 4)
    f.createDimension("num_dim", ndim)
    f.createDimension("num_nodes", nn)
    f.createDimension("num_elem", ne)
    f.createDimension("num_el_blk", nblk)
    f.createVariable("time_whole", "d", ("time_step",))


def coords(f, xyz):
    names = "xyz"[: xyz.shape[1]]
    for c, nm in enumerate(names):
        v = f.createVariable("coord" + nm, "d", ("num_nodes",))
        v[:] = xyz[:, c]
    cn = f.createVariable("coor_names", "c", ("num_dim", "len_name"))
    cn[:] = chars([n for n in names])


def blocks(f, specs):
    """specs: list of (id, name, type, conn (ne, npe) 1-based)."""
    st = f.createVariable("eb_status", "i", ("num_el_blk",))
    st[:] = 1
    pr = f.createVariable("eb_prop1", "i", ("num_el_blk",))
    pr.name = "ID"
    pr[:] = [s[0] for s in specs]
    nm = f.createVariable("eb_names", "c", ("num_el_blk", "len_name"))
    nm[:] = chars([s[1] for s in specs])
    for b, (_bid, _name, typ, conn) in enumerate(specs, 1):
        f.createDimension("num_el_in_blk%d" % b, conn.shape[0])
        f.createDimension("num_nod_per_el%d" % b, conn.shape[1])
        v = f.createVariable("connect%d" % b, "i", ("num_el_in_blk%d" % b, "num_nod_per_el%d" % b))
        v.elem_type = typ
        v[:] = conn


def hex_box(nx):
    """nx hexes in a row: nodes (nx+1)*4, 1-based connectivity."""
    xyz = []
    for k in range(2):
        for j in range(2):
            for i in range(nx + 1):
                xyz.append((float(i), float(j), float(k)))
    n = lambda i, j, k: k * 2 * (nx + 1) + j * (nx + 1) + i + 1
    conn = [[n(i, 0, 0), n(i + 1, 0, 0), n(i + 1, 1, 0), n(i, 1, 0),
             n(i, 0, 1), n(i + 1, 0, 1), n(i + 1, 1, 1), n(i, 1, 1)] for i in range(nx)]
    return np.array(xyz), np.array(conn, dtype=np.int32)


def hex2_steps(path):
    xyz, conn = hex_box(2)
    f = netcdf_file(path, "w", version=1)
    common(f, "hex2 steps", 3, len(xyz), 2, 1)
    coords(f, xyz)
    blocks(f, [(10, "solid", "HEX8", conn)])
    nm = f.createVariable("node_num_map", "i", ("num_nodes",))
    nm[:] = np.arange(1, len(xyz) + 1) * 10
    em = f.createVariable("elem_num_map", "i", ("num_elem",))
    em[:] = [5, 6]
    nodal = ["vel_x", "vel_y", "vel_z", "temp"]
    elem = ["cell_death", "stress_xx_1", "stress_xx_2"]
    f.createDimension("num_nod_var", len(nodal))
    f.createDimension("num_elem_var", len(elem))
    f.createVariable("name_nod_var", "c", ("num_nod_var", "len_name"))[:] = chars(nodal)
    f.createVariable("name_elem_var", "c", ("num_elem_var", "len_name"))[:] = chars(elem)
    tab = f.createVariable("elem_var_tab", "i", ("num_el_blk", "num_elem_var"))
    tab[:] = [[1, 1, 1]]
    t = f.variables["time_whole"]
    nv = [f.createVariable("vals_nod_var%d" % (i + 1), "d", ("time_step", "num_nodes"))
          for i in range(len(nodal))]
    ev = [f.createVariable("vals_elem_var%deb1" % (i + 1), "d", ("time_step", "num_el_in_blk1"))
          for i in range(len(elem))]
    for s in range(3):
        t[s] = 0.5 * s
        for i, v in enumerate(nv):
            v[s, :] = xyz[:, i % 3] * (s + 1) if i < 3 else 300.0 + s + xyz[:, 0]
        ev[0][s, :] = [0.0, 1.0 if s == 2 else 0.0]
        ev[1][s, :] = [1.0 + s, 2.0 + s]
        ev[2][s, :] = [3.0 + s, 4.0 + s]
    f.close()


def shell_beam(path):
    xyz = np.array([(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)], dtype=float)
    quads = np.array([[1, 2, 5, 4], [2, 3, 6, 5]], dtype=np.int32)
    bars = np.array([[1, 2], [2, 3]], dtype=np.int32)
    f = netcdf_file(path, "w", version=2)
    common(f, "shell and beams", 2, len(xyz), 4, 2)
    coords(f, xyz)
    blocks(f, [(0, "wall", "SHELL4", quads), (7, "", "BAR2", bars)])
    f.close()


def mixed(path):
    xyz, conn = hex_box(1)
    xyz = np.vstack([xyz, [(0.5, 0.5, 2.0)]])
    tets = np.array([[5, 6, 7, 9]], dtype=np.int32)
    f = netcdf_file(path, "w", version=2)
    common(f, "hex and tet", 3, len(xyz), 2, 2)
    coords(f, xyz)
    blocks(f, [(1, "hex", "HEX8", conn), (2, "tet", "TETRA4", tets)])
    elem = ["pressure", "eqps"]
    f.createDimension("num_elem_var", len(elem))
    f.createVariable("name_elem_var", "c", ("num_elem_var", "len_name"))[:] = chars(elem)
    tab = f.createVariable("elem_var_tab", "i", ("num_el_blk", "num_elem_var"))
    tab[:] = [[1, 1], [0, 1]]
    t = f.variables["time_whole"]
    p1 = f.createVariable("vals_elem_var1eb1", "d", ("time_step", "num_el_in_blk1"))
    q1 = f.createVariable("vals_elem_var2eb1", "d", ("time_step", "num_el_in_blk1"))
    q2 = f.createVariable("vals_elem_var2eb2", "d", ("time_step", "num_el_in_blk2"))
    for s in range(2):
        t[s] = float(s)
        p1[s, :] = [10.0 * s]
        q1[s, :] = [0.1 * s]
        q2[s, :] = [0.2 * s]
    f.close()


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "corpus_exodus")
    os.makedirs(out, exist_ok=True)
    for fn in (hex2_steps, shell_beam, mixed):
        p = os.path.join(out, fn.__name__ + ".e")
        fn(p)
        print(p, os.path.getsize(p))
