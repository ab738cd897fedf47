#include "workers/calib_noise.h"

#include <errno.h>
#include <math.h>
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

int calnoise_solve(const struct calnoise_pair *pairs, size_t n, int bits,
		   const unsigned char *mask, struct calnoise_result *r, struct vt_err *err)
{
	unsigned char *own = NULL;
	double maxdn = (double)((1u << bits) - 1);

	memset(r, 0, sizeof(*r));
	if (n < 3 || n > CALNOISE_MAX_PAIRS)
		return vt_errf(err, -VT_ERANGE, "noise: %zu flat-field pairs; need 3..%d", n,
			       CALNOISE_MAX_PAIRS);
	if (bits < 8 || bits > 16)
		return vt_errf(err, -VT_ERANGE, "noise: %d bits", bits);
	size_t w = pairs[0].a->width, h = pairs[0].a->height, ch = pairs[0].a->channels, np = w * h;
	for (size_t k = 0; k < n; k++) {
		const struct vt_image *a = pairs[k].a, *b = pairs[k].b;
		if (a->width != w || a->height != h || a->channels != ch || b->width != w ||
		    b->height != h || b->channels != ch)
			return vt_errf(err, -VT_ERANGE, "noise: pair %zu is not %zux%zux%zu", k, w, h, ch);
		if (!(pairs[k].exposure_ms > 0))
			return vt_errf(err, -VT_ERANGE, "noise: pair %zu exposure %g ms", k,
				       pairs[k].exposure_ms);
	}
	r->n_pairs = n;
	/* the clip level in linear DN: the highest value any frame takes */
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
	double x[CALNOISE_MAX_PAIRS], y[CALNOISE_MAX_PAIRS], wt[CALNOISE_MAX_PAIRS];
	double t[CALNOISE_MAX_PAIRS], mu_ok[CALNOISE_MAX_PAIRS];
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
		double sa = 0, sb = 0, sd2 = 0, nsat = 0;
		for (size_t p = 0; p < np; p++) {
			if (!mask[p])
				continue;
			for (size_t c = 0; c < ch; c++) {
				double va = a[p * ch + c], vb = b[p * ch + c];
				sa += va;
				sb += vb;
				sd2 += (va - vb) * (va - vb);
				nsat += va >= clip - 0.5 || vb >= clip - 0.5;
			}
		}
		double N = (double)(nm * ch), ma = sa / N, mb = sb / N;
		r->mu[k] = (ma + mb) / 2;
		r->s2[k] = sd2 / N / 2 - (ma - mb) * (ma - mb) / 2;
		r->sat_frac[k] = nsat / N;
		if (r->sat_frac[k] > 1e-3) {
			r->n_saturated++;
			continue;
		}
		t[nu] = pairs[k].exposure_ms;
		mu_ok[nu] = r->mu[k];
		y[nu] = r->s2[k];
		nu++;
	}
	free(own);
	if (nu < 3)
		return vt_errf(err, -VT_ERANGE,
			       "noise: %zu of %zu flat-field pairs are saturated (more than 0.1 %% of the "
			       "field at the clip); %zu usable, need 3: shorten the exposures",
			       r->n_saturated, n, nu);
	/* mean against exposure: the dark level is the intercept */
	double a0, b0, sa0, sb0;
	for (size_t i = 0; i < nu; i++)
		wt[i] = 1 / fmax(mu_ok[i], 1.0); /* Poisson-like scatter: relative weights */
	line_fit(t, mu_ok, wt, nu, &a0, &b0, &sa0, &sb0);
	r->dark_dn = a0;
	r->sigma_dark = sa0;
	/* photon transfer over the linear part (below 70 % of the clip) */
	size_t m = 0;
	double yy[CALNOISE_MAX_PAIRS];
	for (size_t i = 0; i < nu; i++) {
		if (mu_ok[i] > 0.7 * clip)
			continue;
		x[m] = mu_ok[i] - a0;
		yy[m] = y[i];
		/* var of a variance estimate ~ 2 s2^2 / N */
		wt[m] = 1 / fmax(y[i] * y[i], 1e-12);
		m++;
	}
	r->n_ptc = m;
	if (m < 3)
		return vt_errf(err, -VT_ERANGE,
			       "noise: %zu flat-field pairs below 70 %% of saturation; need 3 (add "
			       "shorter exposures)", m);
	double ai, K, sai, sK;
	line_fit(x, yy, wt, m, &ai, &K, &sai, &sK);
	if (!(K > 0))
		return vt_errf(err, -VT_ENUMERIC, "noise: the photon-transfer slope is %g (no shot noise?)",
			       K);
	r->gain_dn_per_e = K;
	r->sigma_gain = sK;
	r->read_noise_e = ai > 0 ? sqrt(ai) / K : 0;
	/* d sigma_d = d ai / (2 sqrt(ai) K) (+) sigma_d dK / K */
	r->sigma_read_noise = ai > 0 ? hypot(sai / (2 * sqrt(ai) * K), r->read_noise_e * sK / K) : 0;
	r->clip_dn = clip;
	r->saturation_seen = r->n_saturated > 0;
	if (r->saturation_seen) {
		r->saturation_e = (clip - a0) / K;
		r->sigma_saturation = r->saturation_e * sK / K;
	}
	(void)maxdn;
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
	return json_pack("{s:s, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:b, s:I, s:I, s:o}",
			 "method", "emva1288-photon-transfer", "K_dn_per_e", r->gain_dn_per_e,
			 "sigma_K_dn_per_e", r->sigma_gain, "read_noise_e", r->read_noise_e,
			 "sigma_read_noise_e", r->sigma_read_noise, "dark_dn", r->dark_dn,
			 "sigma_dark_dn", r->sigma_dark, "saturation_e", r->saturation_e,
			 "sigma_saturation_e", r->sigma_saturation, "saturation_seen",
			 r->saturation_seen, "pairs_saturated", (json_int_t)r->n_saturated,
			 "pairs_in_ptc", (json_int_t)r->n_ptc, "pairs", pairs);
}
