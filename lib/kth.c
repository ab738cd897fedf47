#include "lib/kth.h"

/* One quickselect (Hoare partition about the middle element) for both types. */
#define KTH_BODY(T)                                                                            \
	size_t lo = 0, hi = n - 1;                                                             \
	while (lo < hi) {                                                                      \
		T piv = v[lo + (hi - lo) / 2];                                                 \
		size_t i = lo, j = hi;                                                         \
		while (i <= j) {                                                               \
			while (v[i] < piv)                                                     \
				i++;                                                           \
			while (v[j] > piv)                                                     \
				j--;                                                           \
			if (i <= j) {                                                          \
				T t = v[i];                                                    \
				v[i] = v[j];                                                   \
				v[j] = t;                                                      \
				i++;                                                           \
				if (j == 0)                                                    \
					break;                                                 \
				j--;                                                           \
			}                                                                      \
		}                                                                              \
		if (k <= j)                                                                    \
			hi = j;                                                                \
		else if (k >= i)                                                               \
			lo = i;                                                                \
		else                                                                           \
			break;                                                                 \
	}                                                                                      \
	return v[k];

float kth_float(float *v, size_t n, size_t k) { KTH_BODY(float) }

double kth_double(double *v, size_t n, size_t k) { KTH_BODY(double) }
