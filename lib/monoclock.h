/*
 * monoclock — the monotonic clock (CLOCK_MONOTONIC) in the units callers
 * want: for timeouts, deadlines and timings, never for wall time. One copy
 * for the tree (there were 22 private ones). Never fails.
 */
#ifndef VT_MONOCLOCK_H
#define VT_MONOCLOCK_H

#include <stdint.h>

uint64_t mono_ns(void);
long long mono_us(void);
long long mono_ms(void);
double mono_s(void);

#endif
