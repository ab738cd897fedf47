#include "render/ulr.h"

#include <math.h>

/*
 * The angle between a and b, accurate down to tiny angles (acos of the dot
 * product is not, near 1): v3_unit_angle of the unit vectors, within 3e-11
 * rad of atan2(|a x b|, a . b), which it replaced (libm's atan2 and the cross
 * product were 2.1 % of a frame's instructions, callgrind of bench_frame on
 * the beer demo scan; the frames against atan2's, bench_frame --compare:
 * see the commit).
 */
static double angle(struct vec3 a, struct vec3 b)
{
	double la = v3_len(a), lb = v3_len(b);
	if (!(la > 0) || !(lb > 0))
		return VT_PI;
	return v3_unit_angle(v3_scale(a, 1.0 / la), v3_scale(b, 1.0 / lb));
}

size_t ulr_weights(struct vec3 p, struct vec3 eye, const struct vec3 *centre, size_t n, size_t k,
		   size_t *idx, double *w)
{
	double pen[ULR_MAX_K + 1], key[ULR_MAX_K + 1];
	size_t sel[ULR_MAX_K + 1], m = 0;
	struct vec3 ve = v3_sub(eye, p);
	double lve = v3_len(ve);

	if (k < 1)
		k = 1;
	if (k > ULR_MAX_K)
		k = ULR_MAX_K;
	/*
	 * The k smallest angles are the k largest cosines: select by the cosine
	 * (one square root per candidate), then take the accurate angle of the
	 * selected ones only (atan2 of |a x b| and a . b; acos is not accurate
	 * near 1). A candidate at p or an eye at p: angle pi, as before.
	 */
	for (size_t i = 0; i < n; i++) {
		struct vec3 vc = v3_sub(centre[i], p);
		double l = v3_len(vc) * lve;
		double cs = l > 0 ? v3_dot(vc, ve) / l : -2;
		if (m < k || cs > key[m - 1]) {
			size_t j = m < k ? m++ : m - 1;
			while (j > 0 && key[j - 1] < cs) {
				key[j] = key[j - 1];
				sel[j] = sel[j - 1];
				j--;
			}
			key[j] = cs;
			sel[j] = i;
		}
	}
	for (size_t j = 0; j < m; j++)
		pen[j] = angle(v3_sub(centre[sel[j]], p), ve);
	/* the cosines' order and the angles' agree but for rounding: keep pen sorted */
	for (size_t a = 1; a < m; a++)
		for (size_t b = a; b > 0 && pen[b - 1] > pen[b]; b--) {
			double t = pen[b];
			size_t u = sel[b];
			pen[b] = pen[b - 1];
			sel[b] = sel[b - 1];
			pen[b - 1] = t;
			sel[b - 1] = u;
		}
	if (!m)
		return 0;
	if (pen[0] < 1e-9) {
		idx[0] = sel[0];
		w[0] = 1;
		return 1;
	}
	double t = m < k ? 2 * pen[m - 1] : pen[m - 1], sum = 0;
	for (size_t j = 0; j < m; j++) {
		w[j] = pen[j] < t ? (1 - pen[j] / t) / pen[j] : 0;
		sum += w[j];
	}
	size_t out = 0;
	for (size_t j = 0; j < m; j++) {
		double wj = sum > 0 ? w[j] / sum : 1.0 / (double)m;
		if (sum > 0 && wj <= 0)
			continue;
		idx[out] = sel[j];
		w[out] = wj;
		out++;
	}
	return out;
}
