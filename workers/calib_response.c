#include "workers/calib_response.h"

#include <errno.h>
#include <lapacke.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/*
 * Hat weight, zero at both ends of the codes: [lo, maxdn - lo], lo = half the
 * DN step (0 at step 1). A frame read at a coarser step (12 bits through 8:
 * codes 16 k + 8) has its lowest code for "black" and its highest for
 * "clipped" inside 0..maxdn: at a weight above 0, the clipped samples pulled
 * the unconstrained top knots and through the gauge scaled f^-1 by 0.81.
 */
static double hat(double z, double maxdn, double lo)
{
	double hi = maxdn - lo, w = z - lo < hi - z ? z - lo : hi - z;
	return w > 0 ? w / ((hi - lo) / 2) : 0;
}

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* g (ln f^-1) at DN z: linear between the knots kn DN apart, K of them */
static double g_at(double z, size_t kn, size_t K, const double *g)
{
	double q = z / (double)kn;
	size_t k = (size_t)q < K - 1 ? (size_t)q : K - 2;
	double f = q - (double)k;
	return (1 - f) * g[k] + f * g[k + 1];
}

/* ln E_i of one sample from its exposures at DN >= zd only (the well-measured
 * range; -INFINITY: all), weighted as in the fit; 0 when it has none there */
static int sample_ln_e(const double *dz, const double *exposure_ms, size_t n_exp, double maxdn,
		       double lo, size_t kn, size_t K, const double *g, double zd, double *e)
{
	double D = 0, c = 0;

	for (size_t j = 0; j < n_exp; j++) {
		double z = dz[j], w = hat(z, maxdn, lo);
		if (!(w > 0) || z < zd)
			continue;
		D += w * w;
		c += w * w * (g_at(z, kn, K, g) - log(exposure_ms[j]));
	}
	if (!(D > 0))
		return 0;
	*e = c / D;
	return 1;
}

/*
 * The dark end, below 5 % of the range. There the hat weight is small and the
 * smoothness term, constant in ln f^-1 where ln f^-1 bends most (it goes to
 * -inf at the dark level), extrapolates a straight ln f^-1: 3x the true f^-1
 * at 8-bit code 24, 7x at code 8. Instead, each knot there gets what the data
 * say directly: the mean of E_i t_j over the observations that fall on it,
 * with E_i from the same sample's exposures in the well-measured range (the
 * fitted g, above 5 %). Knots with no observations take ln f^-1 interpolated
 * between their measured neighbours; below the lowest measured knot, f^-1 is
 * linear down to 0 at DN 0 (the table's y is relative to the dark level, and
 * the sensor is linear in electrons there). From 2.5 % to 5 % the fit takes
 * over. The lowest code of frames read at a coarser step (black) is left
 * out: it holds every exposure below it, so its mean says nothing about its
 * code.
 */
static int dark_end(const double *dn, size_t n_samples, const double *exposure_ms, size_t n_exp,
		    double maxdn, double lo, size_t kn, size_t K, const double *g, double *xz,
		    struct vt_err *err)
{
	double zd = 0.05 * maxdn;
	size_t kd = (size_t)(zd / (double)kn); /* knots 1..kd are replaced */
	double *sx = calloc(kd + 1, sizeof(double)), *sw = calloc(kd + 1, sizeof(double));

	if (!sx || !sw) {
		free(sx);
		free(sw);
		return vt_errf(err, -ENOMEM, "response: out of memory");
	}
	if (kd + 1 >= K)
		kd = K - 2;
	for (size_t i = 0; i < n_samples; i++) {
		const double *dz = dn + i * n_exp;
		double e;
		if (!sample_ln_e(dz, exposure_ms, n_exp, maxdn, lo, kn, K, g, zd, &e))
			continue;
		for (size_t j = 0; j < n_exp; j++) {
			double z = dz[j];
			if (!(hat(z, maxdn, lo) > 0) || z >= (double)kd * (double)kn + (double)kn / 2)
				continue;
			/* the observation's knot, nearest: codes of a coarse step sit on knots */
			size_t k = (size_t)floor(z / (double)kn + 0.5);
			if (k < 1 || k > kd)
				continue;
			sx[k] += exp(e) * exposure_ms[j];
			sw[k] += 1;
		}
	}
	/*
	 * A knot is measured when it has at least 10 observations and half the median
	 * count of the knots that have any: where the observations thin out (the
	 * dimmest sample at the shortest exposure) only the upper part of a knot's
	 * span is reached, and the mean comes out high (+15 % at 12 bits).
	 */
	double *cnt = malloc((kd + 1) * sizeof(double)), need;
	size_t nc = 0;
	if (!cnt) {
		free(sx);
		free(sw);
		return vt_errf(err, -ENOMEM, "response: out of memory");
	}
	for (size_t k = 1; k <= kd; k++)
		if (sw[k] > 0)
			cnt[nc++] = sw[k];
	qsort(cnt, nc, sizeof(double), cmp_dbl);
	need = nc ? fmax(10, 0.5 * cnt[nc / 2]) : 1;
	size_t klow = 0, prev = 0;
	for (size_t k = 1; k <= kd; k++) {
		if (sw[k] < need)
			continue;
		xz[k] = sx[k] / sw[k];
		if (!klow)
			klow = k;
		/* the unmeasured knots between two measured ones: ln f^-1 interpolated */
		if (prev)
			for (size_t m = prev + 1; m < k; m++)
				xz[m] = exp(log(xz[prev]) + (log(xz[k]) - log(xz[prev])) *
					    (double)(m - prev) / (double)(k - prev));
		prev = k;
	}
	if (prev) {
		/* up to the fitted curve at kd + 1 */
		size_t k = kd + 1;
		for (size_t m = prev + 1; m < k; m++)
			xz[m] = exp(log(xz[prev]) + (g[k] - log(xz[prev])) * (double)(m - prev) /
				    (double)(k - prev));
		/* from 2.5 % to 5 % a blend in ln f^-1 into the fit, which is good there:
		 * the forward table's samples are ~20 DN apart at 5 %, so a step between
		 * the two would show above 5 % */
		for (size_t m = klow; m <= kd; m++) {
			double w = ((double)(m * kn) - zd / 2) / (zd / 2);
			if (w > 0)
				xz[m] = exp((1 - w) * log(xz[m]) + w * g[m]);
		}
		for (size_t m = 1; m < klow; m++)
			xz[m] = xz[klow] * (double)m / (double)klow;
	}
	free(cnt);
	free(sx);
	free(sw);
	return 0;
}

int calresp_solve(const double *dn, size_t n_samples, const double *exposure_ms, size_t n_exp,
		  int bits, const struct calresp_opts *o, struct calresp_result *r,
		  struct vt_err *err)
{
	struct calresp_opts d = { 20, 0, 1 };
	double maxdn, *A = NULL, *rhs = NULL, *bi = NULL;
	int *ki = NULL;
	unsigned char *mark = NULL;
	size_t K, kn;
	int rc = 0;

	if (o)
		d = *o;
	memset(r, 0, sizeof(*r));
	if (bits < 8 || bits > 16)
		return vt_errf(err, -VT_ERANGE, "response: %d bits is not in 8..16", bits);
	if (n_exp < 2 || n_samples < 2)
		return vt_errf(err, -VT_ERANGE, "response: %zu samples x %zu exposures; need 2 x 2",
			       n_samples, n_exp);
	for (size_t j = 0; j < n_exp; j++)
		if (!(exposure_ms[j] > 0) || !isfinite(exposure_ms[j]))
			return vt_errf(err, -VT_ERANGE, "response: exposure %zu is %g ms", j,
				       exposure_ms[j]);
	maxdn = (double)((1u << bits) - 1);
	if (d.dn_step == 0)
		d.dn_step = 1;
	if (!(d.dn_step >= 1) || d.dn_step > maxdn / 16)
		return vt_errf(err, -VT_ERANGE, "response: DN step %g is not in 1..%g", d.dn_step,
			       maxdn / 16);
	double lo = d.dn_step > 1 ? d.dn_step / 2 : 0;
	kn = d.knot_dn > 0 ? (size_t)d.knot_dn : bits > 10 ? (size_t)1 << (bits - 10) : 1;
	K = (size_t)ceil(maxdn / (double)kn) + 1;
	/* coverage: which DN the usable samples reach */
	size_t used = 0;
	double zlo = maxdn, zhi = 0;
	for (size_t i = 0; i < n_samples; i++) {
		size_t m = 0;
		for (size_t j = 0; j < n_exp; j++) {
			double z = dn[i * n_exp + j];
			if (!isfinite(z) || z < 0 || z > maxdn)
				return vt_errf(err, -VT_ERANGE, "response: sample %zu exposure %zu: DN %g "
					       "outside 0..%g", i, j, z, maxdn);
			if (hat(z, maxdn, lo) > 0) {
				m++;
				zlo = fmin(zlo, z);
				zhi = fmax(zhi, z);
			}
		}
		used += m >= 2;
	}
	if (used < 2 || zlo > 0.05 * maxdn || zhi < 0.95 * maxdn)
		return vt_errf(err, -VT_ERANGE,
			       "response: the stack covers DN %.0f..%.0f with %zu usable samples; it must "
			       "reach 5 %%..95 %% of 0..%.0f (longer/shorter exposures or a wider ramp)",
			       zlo, zhi, used, maxdn);
	A = calloc(K * K, sizeof(double));
	rhs = calloc(K, sizeof(double));
	bi = calloc(K, sizeof(double));
	ki = malloc(2 * n_exp * sizeof(int));
	mark = calloc(K, 1);
	if (!A || !rhs || !bi || !ki || !mark) {
		rc = vt_errf(err, -ENOMEM, "response: out of memory for %zu knots", K);
		goto out;
	}
	/*
	 * Normal equations of the data rows with ln E_i eliminated: for sample i,
	 * rows w_j (a_j g_k + b_j g_k+1 - e_i - ln t_j). With D = sum w^2,
	 * c = sum w^2 ln t, the e_i block adds (sum w^2 a a^T) - b b^T / D to A
	 * (b = sum w^2 a) and (sum w^2 ln t a) - b c / D to rhs.
	 */
	double nrows = 0;
	for (size_t i = 0; i < n_samples; i++) {
		double D = 0, c = 0;
		int nk = 0;
		for (size_t j = 0; j < n_exp; j++) {
			double z = dn[i * n_exp + j], w = hat(z, maxdn, lo), lt = log(exposure_ms[j]);
			if (!(w > 0))
				continue;
			double w2 = w * w, q = z / (double)kn;
			size_t k = (size_t)q;
			if (k >= K - 1)
				k = K - 2;
			double f = q - (double)k, a[2] = { 1 - f, f };
			size_t kk[2] = { k, k + 1 };
			for (int s = 0; s < 2; s++) {
				for (int t = 0; t < 2; t++)
					A[kk[s] * K + kk[t]] += w2 * a[s] * a[t];
				rhs[kk[s]] += w2 * lt * a[s];
				if (!mark[kk[s]]) {
					mark[kk[s]] = 1;
					ki[nk++] = (int)kk[s];
				}
				bi[kk[s]] += w2 * a[s];
			}
			D += w2;
			c += w2 * lt;
			nrows++;
		}
		if (D > 0) {
			for (int s = 0; s < nk; s++) {
				for (int t = 0; t < nk; t++)
					A[(size_t)ki[s] * K + ki[t]] -= bi[ki[s]] * bi[ki[t]] / D;
				rhs[ki[s]] -= bi[ki[s]] * c / D;
			}
		}
		for (int s = 0; s < nk; s++)
			bi[ki[s]] = 0, mark[ki[s]] = 0;
	}
	/* smoothness on the knots, scaled to the data density so lambda means the same at any
	 * sample count; constant weight, so the ends are extrapolated smoothly */
	double l2 = d.lambda * d.lambda * nrows / (double)K;
	for (size_t k = 1; k + 1 < K; k++) {
		size_t kk[3] = { k - 1, k, k + 1 };
		double a[3] = { 1, -2, 1 };
		for (int s = 0; s < 3; s++)
			for (int t = 0; t < 3; t++)
				A[kk[s] * K + kk[t]] += l2 * a[s] * a[t];
	}
	/* gauge: g(maxdn) = 0 */
	{
		double q = maxdn / (double)kn;
		size_t k = (size_t)q;
		if (k >= K - 1)
			k = K - 2;
		double f = q - (double)k, a[2] = { 1 - f, f }, big = 1e3 * (nrows + 1);
		size_t kk[2] = { k, k + 1 };
		for (int s = 0; s < 2; s++)
			for (int t = 0; t < 2; t++)
				A[kk[s] * K + kk[t]] += big * a[s] * a[t];
	}
	double *Acopy = malloc(K * K * sizeof(double));
	if (!Acopy) {
		rc = vt_errf(err, -ENOMEM, "response: out of memory");
		goto out;
	}
	memcpy(Acopy, A, K * K * sizeof(double));
	/* A holds both triangles: column-major reads it as is (no transposed copy) */
	lapack_int info = LAPACKE_dposv(LAPACK_COL_MAJOR, 'U', (lapack_int)K, 1, A, (lapack_int)K,
					rhs, (lapack_int)K);
	if (info) {
		free(Acopy);
		rc = vt_errf(err, -VT_ENUMERIC, "response: the knot system is singular (LAPACK %d)",
			     (int)info);
		goto out;
	}
	double *g = rhs;
	/* residuals: e_i from g, then the data rows */
	double ss = 0, nn = 0, nrow = 0;
	for (size_t i = 0; i < n_samples; i++) {
		double e;
		if (!sample_ln_e(dn + i * n_exp, exposure_ms, n_exp, maxdn, lo, kn, K, g, -INFINITY,
				 &e))
			continue;
		for (size_t j = 0; j < n_exp; j++) {
			double z = dn[i * n_exp + j], w = hat(z, maxdn, lo);
			if (!(w > 0))
				continue;
			double res = g_at(z, kn, K, g) - e - log(exposure_ms[j]);
			ss += w * w * res * res;
			nn += w * w;
			nrow++;
		}
	}
	r->rms_residual = nn > 0 ? sqrt(ss / nn) : 0;
	/* uncertainty of g at the knots: diag of the inverse of the (re-used) normal matrix,
	 * times the residual variance; RMS over 5..95 % of the range */
	{
		size_t k0 = (size_t)(0.05 * maxdn / (double)kn), k1 = (size_t)(0.95 * maxdn / (double)kn);
		lapack_int inf2 = LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', (lapack_int)K, Acopy,
						 (lapack_int)K);
		if (!inf2 && !LAPACKE_dpotri(LAPACK_COL_MAJOR, 'U', (lapack_int)K, Acopy,
					     (lapack_int)K)) {
			double s = 0;
			for (size_t k = k0; k <= k1; k++)
				s += Acopy[k * K + k];
			double dof = nrow - (double)K - (double)used;
			r->sigma_rel = sqrt(s / (double)(k1 - k0 + 1) * ss / (dof > 1 ? dof : 1));
		}
	}
	free(Acopy);
	/* the forward table: y at x = i/(n-1); f^-1(z) = exp(g(z)) made monotone */
	double *xz = malloc(K * sizeof(double));
	if (!xz) {
		rc = vt_errf(err, -ENOMEM, "response: out of memory");
		goto out;
	}
	for (size_t k = 0; k < K; k++) {
		double z = fmin((double)(k * kn), maxdn);
		xz[k] = exp(g[k]);
		(void)z;
	}
	xz[0] = 0;
	if ((rc = dark_end(dn, n_samples, exposure_ms, n_exp, maxdn, lo, kn, K, g, xz, err))) {
		free(xz);
		goto out;
	}
	for (size_t k = 1; k < K; k++)
		if (!(xz[k] > xz[k - 1]))
			xz[k] = xz[k - 1] + 1e-12;
	struct rig_response *rs = &r->response;
	snprintf(rs->kind, sizeof(rs->kind), "table");
	rs->n = RIG_RESPONSE_SAMPLES;
	double xtop = xz[K - 1];
	{
		/* x at the knot of maxdn: interpolate, normalise so that f^-1(maxdn) = 1 */
		double q = maxdn / (double)kn;
		size_t k = (size_t)q < K - 1 ? (size_t)q : K - 2;
		double f = q - (double)k;
		xtop = (1 - f) * xz[k] + f * xz[k + 1];
	}
	size_t k = 0;
	for (size_t i = 0; i < rs->n; i++) {
		double x = (double)i / (double)(rs->n - 1) * xtop, y;
		while (k + 2 < K && xz[k + 1] < x)
			k++;
		double t = (x - xz[k]) / (xz[k + 1] - xz[k]);
		t = t < 0 ? 0 : t > 1 ? 1 : t;
		y = ((double)k + t) * (double)kn / maxdn;
		rs->table[i] = y > 1 ? 1 : y;
	}
	rs->table[0] = 0;
	rs->table[rs->n - 1] = 1;
	for (size_t i = 1; i < rs->n; i++)
		if (rs->table[i] < rs->table[i - 1])
			rs->table[i] = rs->table[i - 1];
	free(xz);
	r->n_samples = n_samples;
	r->n_exposures = n_exp;
	r->n_used = used;
out:
	free(A);
	free(rhs);
	free(bi);
	free(ki);
	free(mark);
	return rc;
}

static double px_value(const struct vt_image *im, size_t p)
{
	const float *v = im->data + p * im->channels;
	double s = 0;

	for (size_t c = 0; c < im->channels; c++)
		s += v[c];
	return s / (double)im->channels;
}

size_t calresp_pick_samples(const struct vt_image *frames, size_t n_exp, size_t n, size_t *idx)
{
	const struct vt_image *mid = &frames[n_exp / 2];
	size_t np = mid->width * mid->height, got = 0;
	double *v = malloc(np * sizeof(double)), *s = malloc(np * sizeof(double)), lo, hi;
	unsigned char *bin_used = calloc(n ? n : 1, 1);

	if (!v || !s || !bin_used || !n || !np) {
		free(v);
		free(s);
		free(bin_used);
		return 0;
	}
	/* the range of values that light the sensor at the middle exposure */
	for (size_t p = 0; p < np; p++)
		v[p] = px_value(mid, p);
	memcpy(s, v, np * sizeof(double));
	qsort(s, np, sizeof(double), cmp_dbl);
	lo = s[(size_t)(0.02 * (double)(np - 1))];
	hi = s[np - 1];
	free(s);
	/* n bins over (lo, hi], one pixel each, the pixels visited in a stride
	 * that is prime to the row length so picks spread over the image */
	size_t stride = 7919 % np ? 7919 : 7907;
	for (size_t t = 0, p = 0; t < np && got < n; t++, p = (p + stride) % np) {
		if (!(v[p] > lo))
			continue;
		size_t bin = (size_t)((v[p] - lo) / (hi - lo + 1e-9) * (double)n);
		if (bin >= n)
			bin = n - 1;
		if (bin_used[bin])
			continue;
		bin_used[bin] = 1;
		idx[got++] = p;
	}
	free(v);
	free(bin_used);
	return got;
}

int calresp_linearize(const struct rig_response *resp, int bits, const struct vt_image *dn,
		      struct vt_image *lin, struct vt_err *err)
{
	struct rig_curve c;
	double maxdn = (double)((1u << bits) - 1);
	int rc = img_alloc(lin, dn->width, dn->height, dn->channels, err);

	if (rc)
		return rc;
	rig_curve_prepare(resp, &c);
	for (size_t i = 0; i < img_count(dn); i++) {
		double y = dn->data[i] / maxdn;
		y = y < 0 ? 0 : y > 1 ? 1 : y;
		lin->data[i] = (float)(rig_curve_inverse(&c, y) * maxdn);
	}
	return 0;
}

void calresp_compare(const struct rig_response *fit, const struct rig_response *ref, int bits,
		     double lo, double hi, double *rms, double *max)
{
	double maxdn = (double)((1u << bits) - 1), s = 0, m = 0;
	size_t n = 0;

	for (double z = ceil(lo * maxdn); z <= floor(hi * maxdn); z++, n++) {
		double a = rig_response_inverse(fit, z / maxdn), b = rig_response_inverse(ref, z / maxdn);
		double e = fabs(a / b - 1);
		s += e * e;
		m = fmax(m, e);
	}
	*rms = n ? sqrt(s / (double)n) : 0;
	*max = m;
}

json_t *calresp_result_json(const struct calresp_result *r)
{
	return json_pack("{s:s, s:f, s:f, s:I, s:I, s:I}", "method", "debevec-malik",
			 "rms_residual_ln", r->rms_residual, "sigma_rel_knot", r->sigma_rel, "samples",
			 (json_int_t)r->n_samples, "exposures", (json_int_t)r->n_exposures,
			 "samples_used", (json_int_t)r->n_used);
}
