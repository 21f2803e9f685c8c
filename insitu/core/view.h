/* core/view.h -- views onto the solver's arrays (any type, any stride), and sorted-array search. */
#ifndef INSITU_VIEW_H
#define INSITU_VIEW_H

#include "status.h"


typedef struct ins_view {
  const void *data; /* NULL: absent */
  ins_dtype type;
  int64_t stride;   /* bytes between consecutive items */
} ins_view;

static inline double ins_view_get(const ins_view *v, int64_t i) {
  const char *p = (const char *)v->data + i * v->stride;
  switch (v->type) {
  case INS_FLOAT32: return *(const float *)p;
  case INS_FLOAT64: return *(const double *)p;
  case INS_INT32: return *(const int32_t *)p;
  case INS_INT64: return (double)*(const int64_t *)p;
  case INS_UINT8: return *(const uint8_t *)p;
  }
  return 0.0;
}
static inline int64_t ins_view_geti(const ins_view *v, int64_t i) {
  const char *p = (const char *)v->data + i * v->stride;
  switch (v->type) {
  case INS_FLOAT32: return (int64_t) * (const float *)p;
  case INS_FLOAT64: return (int64_t) * (const double *)p;
  case INS_INT32: return *(const int32_t *)p;
  case INS_INT64: return *(const int64_t *)p;
  case INS_UINT8: return *(const uint8_t *)p;
  }
  return 0;
}
size_t ins_dtype_size(ins_dtype t);


/* First index of sorted a[0..n) whose value is not below x (n if none). */
static inline int64_t ins_lower_i32(const int32_t *a, int64_t n, int64_t x) {
  int64_t lo = 0, hi = n;
  while (lo < hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (a[mid] < x)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}
/* The same through an order: first k of order[0..n) with a[order[k]] not
 * below x, where a[order[.]] is sorted. */
static inline int64_t ins_lower_i32_by(const int32_t *a, const int32_t *order, int64_t n,
                                       int64_t x) {
  int64_t lo = 0, hi = n;
  while (lo < hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (a[order[mid]] < x)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}

/* A 64-bit hash of an edge (a, b) at a level tag (splitmix64 finaliser). */
static inline uint64_t ins_hash3(int64_t a, int64_t b, int32_t tag) {
  uint64_t k = (uint64_t)a * 0x9E3779B97F4A7C15ull ^ (uint64_t)b ^ ((uint64_t)(uint32_t)tag << 40);
  k ^= k >> 30; /* splitmix64 finaliser */
  k *= 0xBF58476D1CE4E5B9ull;
  k ^= k >> 27;
  k *= 0x94D049BB133111EBull;
  return k ^ (k >> 31);
}

/* A slot of an edge-keyed hash table (the isosurface kernel's vertices, the
 * plane clip's cut points). */
typedef struct ins_iso_slot {
  int64_t a, b;
  int64_t tag;
  int64_t id; /* vertex index + 1, 0 = empty */
} ins_iso_slot;

#endif
