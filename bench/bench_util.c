#include "bench_util.h"
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

void bu_write_vtu(const char *path, const tu_box *b, const bu_array *pa, int npa,
                  const bu_array *ca, int nca) {
  FILE *f = fopen(path, "wb");
  if (!f) {
    perror(path);
    exit(1);
  }
  uint64_t np = (uint64_t)b->n_nodes, nc = (uint64_t)b->n_hex;
  uint64_t off = 0;
  fprintf(f, "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" "
             "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n"
             "<Piece NumberOfPoints=\"%llu\" NumberOfCells=\"%llu\">\n",
          (unsigned long long)np, (unsigned long long)nc);
  fprintf(f, "<PointData>\n");
  for (int i = 0; i < npa; i++) {
    fprintf(f, "<DataArray type=\"Float64\" Name=\"%s\" NumberOfComponents=\"%d\" "
               "format=\"appended\" offset=\"%llu\"/>\n",
            pa[i].name, pa[i].ncomp, (unsigned long long)off);
    off += 8 + np * 8 * (uint64_t)pa[i].ncomp;
  }
  fprintf(f, "</PointData>\n<CellData>\n");
  for (int i = 0; i < nca; i++) {
    fprintf(f, "<DataArray type=\"Float64\" Name=\"%s\" NumberOfComponents=\"%d\" "
               "format=\"appended\" offset=\"%llu\"/>\n",
            ca[i].name, ca[i].ncomp, (unsigned long long)off);
    off += 8 + nc * 8 * (uint64_t)ca[i].ncomp;
  }
  fprintf(f, "</CellData>\n");
  uint64_t o_pts = off, o_conn = o_pts + 8 + np * 24, o_off = o_conn + 8 + nc * 64,
           o_typ = o_off + 8 + nc * 8;
  fprintf(f, "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"appended\" "
             "offset=\"%llu\"/></Points>\n"
             "<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"%llu\"/>\n"
             "<DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"%llu\"/>\n"
             "<DataArray type=\"UInt8\" Name=\"types\" format=\"appended\" offset=\"%llu\"/></Cells>\n"
             "</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_",
          (unsigned long long)o_pts, (unsigned long long)o_conn, (unsigned long long)o_off,
          (unsigned long long)o_typ);
  for (int i = 0; i < npa; i++) {
    uint64_t s = np * 8 * (uint64_t)pa[i].ncomp;
    fwrite(&s, 8, 1, f);
    fwrite(pa[i].data, 8, np * (uint64_t)pa[i].ncomp, f);
  }
  for (int i = 0; i < nca; i++) {
    uint64_t s = nc * 8 * (uint64_t)ca[i].ncomp;
    fwrite(&s, 8, 1, f);
    fwrite(ca[i].data, 8, nc * (uint64_t)ca[i].ncomp, f);
  }
  uint64_t s_pts = np * 24, s_conn = nc * 64, s_off = nc * 8, s_typ = nc;
  fwrite(&s_pts, 8, 1, f);
  fwrite(b->xyz, 8, np * 3, f);
  fwrite(&s_conn, 8, 1, f);
  fwrite(b->conn, 8, nc * 8, f);
  fwrite(&s_off, 8, 1, f);
  for (uint64_t i = 1; i <= nc; i++) {
    int64_t o = (int64_t)(8 * i);
    fwrite(&o, 8, 1, f);
  }
  fwrite(&s_typ, 8, 1, f);
  for (uint64_t i = 0; i < nc; i++) fputc(12, f);
  fprintf(f, "\n</AppendedData>\n</VTKFile>\n");
  fclose(f);
}

void bu_run_peer(const char *cmd, char *buf, size_t len) {
  buf[0] = 0;
  FILE *pp = popen(cmd, "r");
  if (!pp) return;
  if (!fgets(buf, (int)len, pp)) buf[0] = 0;
  pclose(pp);
  size_t n = strlen(buf);
  if (n && buf[n - 1] == '\n') buf[n - 1] = 0;
}

double bu_json(const char *js, const char *obj, const char *key) {
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\": {", obj);
  const char *p = strstr(js, pat);
  if (!p) return NAN;
  const char *end = strchr(p, '}');
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  const char *q = strstr(p, pat);
  if (!q || (end && q > end)) return NAN;
  return atof(q + strlen(pat));
}

void bu_header(void) {
  printf("%-40s %10s %3s %12s %12s %9s  %s\n", "operation", "elements", "thr", "seconds",
         "peer_sec", "ratio", "peer");
}

void bu_emit(const char *op, long long n, int threads, double s, double peer,
             const char *peer_name) {
  int have = isfinite(peer) && peer > 0;
  printf("%-40s %10lld %3d %12.6f %12.6f %9.2f  %s\n", op, n, threads, s, have ? peer : NAN,
         have ? peer / s : NAN, peer_name);
  fprintf(stderr, "{\"operation\":\"%s\",\"elements\":%lld,\"threads\":%d,\"seconds\":%.6g,"
                  "\"peer\":\"%s\",\"peer_seconds\":%.6g,\"ratio\":%.4g}\n",
          op, n, threads, s, peer_name, have ? peer : -1, have ? peer / s : -1);
  fflush(stdout);
}

double bu_peak_rss_mb(void) {
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;
}

const char *bu_j(double v) {
  static char buf[16][32];
  static int k;
  char *b = buf[k++ % 16];
  if (isfinite(v))
    snprintf(b, 32, "%.15g", v);
  else
    snprintf(b, 32, "null");
  return b;
}
