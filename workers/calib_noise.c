#include "workers/calib_noise.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return x < y ? -1 : x > y;
}

/* Weighted line fit y = a + b x; standard errors from the residual scatter. */
static void line_fit(const double *x, const double *y, const double *w, size_t n, double *a,
		     double *b, double *sa, double *sb)
{
	double S = 0, Sx = 0, Sy = 0, Sxx = 0, Sxy = 0;

	for (size_t i = 0; i < n; i++) {
		S += w[i];
		Sx += w[i] * x[i];
		Sy += w[i] * y[i];
		Sxx += w[i] * x[i] * x[i];
		Sxy += w[i] * x[i] * y[i];
	}
	double D = S * Sxx - Sx * Sx;
	*b = (S * Sxy - Sx * Sy) / D;
	*a = (Sy - *b * Sx) / S;
	double chi = 0;
	for (size_t i = 0; i < n; i++) {
		double e = y[i] - *a - *b * x[i];
		chi += w[i] * e * e;
	}
	double s2 = n > 2 ? chi / (double)(n - 2) : 0;
	*sa = sqrt(s2 * Sxx / D);
	*sb = sqrt(s2 * S / D);
}

/* d ln m / d ln t at pair k: a quadratic through the (up to) 5 nearest usable pairs. */
static double log_slope(const double *lt, const double *lm, size_t n, size_t k)
{
	size_t lo = k >= 2 ? k - 2 : 0, hi = k + 2 < n ? k + 2 : n - 1;
	while (hi - lo < 4 && (lo > 0 || hi + 1 < n)) {
		if (lo > 0)
			lo--;
		else
			hi++;
	}
	size_t m = hi - lo + 1;
	double S[5] = { 0 }, T[3] = { 0 }, x0 = lt[k];
	for (size_t i = lo; i <= hi; i++) {
		double x = lt[i] - x0, p = 1;
		for (int e = 0; e < 5; e++, p *= x)
			S[e] += p;
		T[0] += lm[i];
		T[1] += x * lm[i];
		T[2] += x * x * lm[i];
	}
	if (m < 3) /* a line */
		return (S[0] * T[1] - S[1] * T[0]) / (S[0] * S[2] - S[1] * S[1]);
	/* normal equations of c0 + c1 x + c2 x^2; the slope at x = 0 is c1 (Cramer) */
	double A[3][3] = { { S[0], S[1], S[2] }, { S[1], S[2], S[3] }, { S[2], S[3], S[4] } };
	double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
		     A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
		     A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
	double d1 = A[0][0] * (T[1] * A[2][2] - A[1][2] * T[2]) -
		    T[0] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
		    A[0][2] * (A[1][0] * T[2] - T[1] * A[2][0]);
	return d1 / det;
}

static int solve_pairs(const struct calnoise_pair *pairs, size_t n, int bits, double maxdn,
		       double dn_step, const double *lut, const struct rig_curve *curvep,
		       const unsigned char *mask, struct calnoise_result *r, struct vt_err *err);

/* f^-1 of a raw value: the table for integral DN, the curve otherwise. */
static double inv_dn(const double *lut, const struct rig_curve *c, double v, double maxdn)
{
	if (v >= 0 && v <= maxdn && v == floor(v))
		return lut[(size_t)v];
	return rig_curve_inverse(c, fmin(fmax(v / maxdn, 0), 1));
}

int calnoise_solve(const struct calnoise_pair *pairs, size_t n, int bits, double dn_step,
		   const struct rig_response *resp, const unsigned char *mask,
		   struct calnoise_result *r, struct vt_err *err)
{
	double maxdn = (double)((1u << bits) - 1);
	struct rig_curve curve;

	memset(r, 0, sizeof(*r));
	if (n < 3 || n > CALNOISE_MAX_PAIRS)
		return vt_errf(err, -VT_ERANGE, "noise: %zu flat-field pairs; need 3..%d", n,
			       CALNOISE_MAX_PAIRS);
	if (bits < 8 || bits > 16)
		return vt_errf(err, -VT_ERANGE, "noise: %d bits", bits);
	rig_curve_prepare(resp, &curve);
	/* raw values are integers: the inverse response once per DN */
	double *lut = malloc(((size_t)maxdn + 1) * sizeof(double));
	if (!lut)
		return vt_errf(err, -ENOMEM, "noise: out of memory");
	for (size_t z = 0; z <= (size_t)maxdn; z++)
		lut[z] = rig_curve_inverse(&curve, (double)z / maxdn);
	int rc = solve_pairs(pairs, n, bits, maxdn, dn_step, lut, &curve, mask, r, err);
	free(lut);
	return rc;
}

static int solve_pairs(const struct calnoise_pair *pairs, size_t n, int bits, double maxdn,
		       double dn_step, const double *lut, const struct rig_curve *curvep,
		       const unsigned char *mask, struct calnoise_result *r, struct vt_err *err)
{
	unsigned char *own = NULL;
	struct rig_curve curve = *curvep;
	size_t w = pairs[0].a->width, h = pairs[0].a->height, ch = pairs[0].a->channels, np = w * h;
	for (size_t k = 0; k < n; k++) {
		const struct vt_image *a = pairs[k].a, *b = pairs[k].b;
		if (a->width != w || a->height != h || a->channels != ch || b->width != w ||
		    b->height != h || b->channels != ch)
			return vt_errf(err, -VT_ERANGE, "noise: pair %zu is not %zux%zux%zu", k, w, h, ch);
		if (!(pairs[k].exposure_ms > 0) || (k && !(pairs[k].exposure_ms > pairs[k - 1].exposure_ms)))
			return vt_errf(err, -VT_ERANGE,
				       "noise: pair %zu exposure %g ms (exposures must increase)", k,
				       pairs[k].exposure_ms);
	}
	r->n_pairs = n;
	/* the clip level: the highest raw value any frame takes */
	double clip = 0;
	for (size_t k = 0; k < n; k++)
		for (size_t i = 0; i < np * ch; i++)
			clip = fmax(clip, fmax(pairs[k].a->data[i], pairs[k].b->data[i]));
	if (!mask) {
		float *sum = calloc(np, sizeof(float)), *tmp = malloc(np * sizeof(float));
		own = calloc(np, 1);
		if (!sum || !tmp || !own) {
			free(sum);
			free(tmp);
			free(own);
			return vt_errf(err, -ENOMEM, "noise: out of memory");
		}
		for (size_t k = 0; k < n; k++)
			for (size_t p = 0; p < np; p++)
				sum[p] += pairs[k].a->data[p * ch];
		memcpy(tmp, sum, np * sizeof(float));
		qsort(tmp, np, sizeof(float), cmp_float);
		float thr = 0.5f * tmp[(size_t)(0.99 * (double)(np - 1))];
		for (size_t p = 0; p < np; p++)
			own[p] = thr > 0 && sum[p] > thr;
		free(sum);
		free(tmp);
		mask = own;
	}
	double t[CALNOISE_MAX_PAIRS], m[CALNOISE_MAX_PAIRS], v[CALNOISE_MAX_PAIRS], L[CALNOISE_MAX_PAIRS];
	size_t nm = 0, nu = 0;
	for (size_t p = 0; p < np; p++)
		nm += mask[p] != 0;
	r->n_mask = nm * ch;
	if (nm < 100) {
		free(own);
		return vt_errf(err, -VT_ERANGE, "noise: %zu pixels in the flat field's mask; need 100", nm);
	}
	for (size_t k = 0; k < n; k++) {
		const float *a = pairs[k].a->data, *b = pairs[k].b->data;
		double sa = 0, sb = 0, sd2 = 0, sl = 0, nsat = 0;
		for (size_t p = 0; p < np; p++) {
			if (!mask[p])
				continue;
			for (size_t c = 0; c < ch; c++) {
				double va = a[p * ch + c], vb = b[p * ch + c];
				sa += va;
				sb += vb;
				sd2 += (va - vb) * (va - vb);
				sl += inv_dn(lut, &curve, va, maxdn) + inv_dn(lut, &curve, vb, maxdn);
				nsat += va >= clip - 0.5 || vb >= clip - 0.5;
			}
		}
		double N = (double)(nm * ch), ma = sa / N, mb = sb / N;
		r->mu[k] = (ma + mb) / 2;
		r->s2[k] = sd2 / N / 2 - (ma - mb) * (ma - mb) / 2 - dn_step * dn_step / 12;
		r->lin[k] = sl / (2 * N) * maxdn;
		r->sat_frac[k] = nsat / N;
		if (r->sat_frac[k] > 1e-3) {
			r->n_saturated++;
			continue;
		}
		if (!(r->mu[k] > 0.5))
			continue; /* black: says nothing about the slope */
		t[nu] = pairs[k].exposure_ms;
		m[nu] = r->mu[k];
		v[nu] = r->s2[k];
		L[nu] = r->lin[k];
		nu++;
	}
	free(own);
	if (nu < 3)
		return vt_errf(err, -VT_ERANGE,
			       "noise: %zu of %zu flat-field pairs are saturated (more than 0.1 %% of the "
			       "field at the clip); %zu usable, need 3: shorten the exposures",
			       r->n_saturated, n, nu);
	/* R and the dark level: linear means where the response is best known */
	double x[CALNOISE_MAX_PAIRS], y[CALNOISE_MAX_PAIRS], wt[CALNOISE_MAX_PAIRS];
	size_t q = 0;
	for (size_t i = 0; i < nu; i++)
		if (m[i] >= 0.2 * maxdn && m[i] <= 0.9 * maxdn) {
			x[q] = t[i];
			y[q] = L[i];
			wt[q] = 1 / (L[i] * L[i]); /* relative errors of the response */
			q++;
		}
	if (q < 2)
		return vt_errf(err, -VT_ERANGE,
			       "noise: %zu flat-field pairs between 20 %% and 90 %% of the range; need 2 "
			       "(for the linear scale)", q);
	double dark, R, sdark, sR;
	if (q == 2) {
		R = (y[1] - y[0]) / (x[1] - x[0]);
		dark = y[0] - R * x[0];
		sdark = sR = 0;
	} else {
		line_fit(x, y, wt, q, &dark, &R, &sdark, &sR);
	}
	/* photon transfer in t: v / (dm/dt)^2 = kappa^2 sigma_d^2 + kappa t */
	double lt[CALNOISE_MAX_PAIRS], lm[CALNOISE_MAX_PAIRS];
	for (size_t i = 0; i < nu; i++) {
		lt[i] = log(t[i]);
		lm[i] = log(m[i]);
	}
	size_t p = 0;
	for (size_t i = 0; i < nu; i++) {
		if (m[i] > 0.7 * clip)
			continue;
		double dmdt = log_slope(lt, lm, nu, i) * m[i] / t[i];
		if (!(dmdt > 0))
			continue;
		x[p] = t[i];
		y[p] = v[i] / (dmdt * dmdt);
		wt[p] = 1 / fmax(y[p] * y[p], 1e-300); /* a variance's error ~ itself */
		p++;
	}
	r->n_ptc = p;
	if (p < 3)
		return vt_errf(err, -VT_ERANGE,
			       "noise: %zu flat-field pairs below 70 %% of saturation; need 3 (add "
			       "shorter exposures)", p);
	double ai, kappa, sai, sk;
	line_fit(x, y, wt, p, &ai, &kappa, &sai, &sk);
	if (!(kappa > 0))
		return vt_errf(err, -VT_ENUMERIC, "noise: the photon-transfer slope is %g (no shot noise?)",
			       kappa);
	double K = kappa * R;
	r->gain_dn_per_e = K;
	r->e_per_ms = 1 / kappa;
	r->sigma_e_per_ms = sk / (kappa * kappa);
	r->sigma_gain = K * hypot(sk / kappa, R > 0 ? sR / R : 0);
	r->read_noise_e = ai > 0 ? sqrt(ai) / kappa : 0;
	r->sigma_read_noise = ai > 0 ? hypot(sai / (2 * sqrt(ai) * kappa), r->read_noise_e * sk / kappa) : 0;
	r->dark_dn = dark;
	r->sigma_dark = sdark;
	r->clip_dn = clip;
	r->saturation_seen = r->n_saturated > 0;
	if (r->saturation_seen) {
		r->saturation_e = (maxdn - dark) / K;
		r->sigma_saturation = r->saturation_e * r->sigma_gain / K;
	}
	return 0;
}

json_t *calnoise_rig_block(const struct calnoise_result *r, int bits)
{
	double sat = r->saturation_seen ? r->clip_dn : (double)((1u << bits) - 1);

	return json_pack("{s:f, s:f, s:f, s:f, s:s}", "K_dn_per_e", r->gain_dn_per_e,
			 "read_noise_e", r->read_noise_e, "dark_dn", r->dark_dn, "saturation_dn", sat,
			 "source", "emva1288");
}

json_t *calnoise_result_json(const struct calnoise_result *r)
{
	json_t *pairs = json_array();

	for (size_t k = 0; k < r->n_pairs; k++)
		json_array_append_new(pairs, json_pack("{s:f, s:f, s:f}", "mean_dn", r->mu[k],
						       "variance_dn2", r->s2[k], "saturated_fraction",
						       r->sat_frac[k]));
	return json_pack("{s:s, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:b, s:I, s:I, s:o}",
			 "method", "emva1288-photon-transfer", "e_per_ms", r->e_per_ms,
			 "sigma_e_per_ms", r->sigma_e_per_ms, "K_dn_per_e", r->gain_dn_per_e,
			 "sigma_K_dn_per_e", r->sigma_gain, "read_noise_e", r->read_noise_e,
			 "sigma_read_noise_e", r->sigma_read_noise, "dark_dn", r->dark_dn,
			 "sigma_dark_dn", r->sigma_dark, "saturation_e", r->saturation_e,
			 "sigma_saturation_e", r->sigma_saturation, "saturation_seen",
			 r->saturation_seen, "pairs_saturated", (json_int_t)r->n_saturated,
			 "pairs_in_ptc", (json_int_t)r->n_ptc, "pairs", pairs);
}

void calnoise_to_rig_noise(const struct calnoise_result *r, int bits, struct rig_noise *out)
{
	memset(out, 0, sizeof(*out));
	out->K_dn_per_e = r->gain_dn_per_e;
	out->read_noise_e = r->read_noise_e;
	out->dark_dn = r->dark_dn > 0 ? r->dark_dn : 0;
	out->saturation_dn = r->saturation_seen ? r->clip_dn : (double)((1u << bits) - 1);
	snprintf(out->source, sizeof(out->source), "emva1288");
}
