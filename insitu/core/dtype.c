/* core/dtype.c -- sizes of the element types of the solver's arrays. */
#include "view.h"

size_t ins_dtype_size(ins_dtype t) {
  switch (t) {
  case INS_FLOAT32: return 4;
  case INS_FLOAT64: return 8;
  case INS_INT32: return 4;
  case INS_INT64: return 8;
  case INS_UINT8: return 1;
  }
  return 0;
}
