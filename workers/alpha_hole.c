#include "workers/alpha_hole.h"

#include <math.h>

void alpha_hole_add(struct alpha_hole_sum *s, double d, double nl, size_t m)
{
	if (m == 0 || !isfinite(nl) || nl < 0)
		return;
	s->excess += d - nl;
	s->var += (M_PI / 2 - 1) * nl * nl / (double)m;
}

double alpha_hole_z(const struct alpha_hole_sum *s)
{
	if (s->var > 0)
		return s->excess / sqrt(s->var);
	return s->excess > 0 ? INFINITY : 0;
}

double alpha_hole_region_z(const float *D, const float *NL, const struct vt_image *obs,
			   const struct vt_image *ref, size_t K, const size_t *px, size_t n)
{
	struct alpha_hole_sum sum = { 0, 0 };
	for (size_t i = 0; i < n; i++) {
		size_t p = px[i], m = 0;
		for (size_t k = 0; k < K; k++)
			for (int c = 0; c < 3; c++)
				m += isfinite(obs[k].data[3 * p + c]) && isfinite(ref[k].data[3 * p + c]);
		alpha_hole_add(&sum, D[p], NL[p], m);
	}
	return alpha_hole_z(&sum);
}
