/*
 * kth — the k-th smallest value of an array (quickselect), for medians and
 * percentiles in the fits. The array is reordered; O(n) on average, no
 * allocation. k < n, n > 0 (our bug otherwise).
 */
#ifndef VT_KTH_H
#define VT_KTH_H

#include <stddef.h>

float kth_float(float *v, size_t n, size_t k);
double kth_double(double *v, size_t n, size_t k);

#endif
