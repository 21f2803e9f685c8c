/* core/threads.c -- the number of threads the kernels use (output.threads). */
#include "clock.h"

static int g_threads = 1;
int ins_threads_get(void) { return g_threads; }
void ins_threads_set(int n) { g_threads = n > 0 ? n : 1; }
