/* kernels/seam_set.c -- a set of mesh edges by the coordinates of their ends
 * (open addressing on a hash of the six coordinates): the seams that the
 * feature-edge kernel leaves to other ranks. */
#include "alloc.h"
#include "seam_set.h"

#include <stdlib.h>

static uint64_t hash_pair(const double *pq) {
  uint64_t h = 0x9E3779B97F4A7C15ull;
  for (int k = 0; k < 6; k++) {
    double v = pq[k] == 0 ? 0.0 : pq[k];
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    h ^= u + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
  }
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  return h ^ (h >> 29);
}

/* p, q in lexicographic order into out[6]. */
void ins_seam_order_pair(const double *p, const double *q, double *out) {
  bool swap = p[0] != q[0] ? p[0] > q[0] : p[1] != q[1] ? p[1] > q[1] : p[2] > q[2];
  memcpy(out, swap ? q : p, 3 * sizeof *out);
  memcpy(out + 3, swap ? p : q, 3 * sizeof *out);
}

void ins_seam_free(ins_seam *s) {
  ins_free(s->xyz);
  ins_free(s->tab);
  ins_free(s->decision);
  memset(s, 0, sizeof *s);
}

int64_t ins_seam_find(const ins_seam *s, const double *p, const double *q) {
  if (!s || s->n == 0) return -1;
  double pq[6];
  ins_seam_order_pair(p, q, pq);
  uint64_t mask = (uint64_t)s->cap - 1;
  for (uint64_t h = hash_pair(pq) & mask; s->tab[h] >= 0; h = (h + 1) & mask)
    if (memcmp(s->xyz + 6 * s->tab[h], pq, sizeof pq) == 0) return s->tab[h];
  return -1;
}

bool ins_seam_has(const ins_seam *s, const double *p, const double *q) {
  return ins_seam_find(s, p, q) >= 0;
}

ins_status ins_seam_index(ins_err *e, ins_seam *s) {
  int64_t cap = 16;
  while (cap < 2 * s->n) cap *= 2;
  if (cap > s->cap) {
    ins_free(s->tab);
    s->cap = 0;
    s->tab = ins_malloc((size_t)cap * sizeof *s->tab);
    INS_CHECK(e, s->tab, INS_ERR_NOMEM, "edges: out of memory for %lld seam edges",
              (long long)s->n);
    s->cap = cap;
  }
  for (int64_t i = 0; i < s->cap; i++) s->tab[i] = -1;
  uint64_t mask = (uint64_t)s->cap - 1;
  for (int64_t i = 0; i < s->n; i++) {
    uint64_t h = hash_pair(s->xyz + 6 * i) & mask;
    while (s->tab[h] >= 0) h = (h + 1) & mask;
    s->tab[h] = i;
  }
  return INS_OK;
}
