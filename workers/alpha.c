#include "workers/alpha.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void alpha_opts_default(struct alpha_opts *o)
{
	o->alpha_t = 0.05;
	o->n_e = 50;
	o->diff_thr = 0.02;
	o->resid_thr = 0.1;
	o->n_speck = 10;
}

void alpha_result_free(struct alpha_result *res)
{
	if (!res)
		return;
	img_free(&res->alpha);
	img_free(&res->fg);
	img_free(&res->raw);
}

/* Measured alpha and F of one pixel (K backdrops); see alpha.h. */
static void fit_pixel(const struct vt_image *obs, const struct vt_image *ref, size_t K,
		      size_t p, const struct alpha_opts *o, float *alpha, float F[3],
		      bool *unexplained)
{
	double mc[3] = { 0 }, mb[3] = { 0 }, num = 0, den = 0, diff = 0;
	size_t cnt[3] = { 0 };
	bool sat = false;

	for (size_t k = 0; k < K; k++)
		for (int c = 0; c < 3; c++) {
			double C = obs[k].data[3 * p + c], B = ref[k].data[3 * p + c];
			if (!isfinite(C) || !isfinite(B)) {
				sat = true;
				continue;
			}
			mc[c] += C;
			mb[c] += B;
			cnt[c]++;
		}
	for (int c = 0; c < 3; c++)
		if (cnt[c])
			mc[c] /= cnt[c], mb[c] /= cnt[c];
	if (sat) {
		*alpha = 1;
		*unexplained = true;
		for (int c = 0; c < 3; c++)
			F[c] = (float)fmax(mc[c], 0);
		return;
	}
	for (size_t k = 0; k < K; k++)
		for (int c = 0; c < 3; c++) {
			double dC = obs[k].data[3 * p + c] - mc[c], dB = ref[k].data[3 * p + c] - mb[c];
			num += dC * dB;
			den += dB * dB;
			diff += fabs(obs[k].data[3 * p + c] - ref[k].data[3 * p + c]);
		}
	double beta;
	*unexplained = false;
	if (den > 1e-8 * (double)(3 * K)) {
		beta = fmin(fmax(num / den, 0), 1);
		/* residual of C = F + beta B: light the backdrop behind cannot explain */
		double res = 0, var = 0;
		for (size_t k = 0; k < K; k++)
			for (int c = 0; c < 3; c++) {
				double dC = obs[k].data[3 * p + c] - mc[c];
				double dB = ref[k].data[3 * p + c] - mb[c];
				res += (dC - beta * dB) * (dC - beta * dB);
				var += dC * dC;
			}
		*unexplained = den > 1e-3 * (double)(3 * K) && res > o->resid_thr * fmax(var, den);
	} else {
		beta = diff / (double)(3 * K) > o->diff_thr ? 0 : 1;
	}
	*alpha = (float)(1 - beta);
	for (int c = 0; c < 3; c++)
		F[c] = (float)fmax(mc[c] - beta * mb[c], 0);
}

/*
 * Flip 4-connected regions of pixels equal to `val` (0 = empty, 1 = silhouette)
 * with fewer than `limit` pixels to the other value; empty regions touching the
 * image border are never filled (they are the background).
 */
static int flip_small(float *S, size_t W, size_t H, float val, size_t limit, size_t *flipped)
{
	size_t n = W * H, *stack = NULL, *comp = NULL;
	unsigned char *seen = NULL;
	int rc = 0;

	*flipped = 0;
	if (!limit)
		return 0;
	stack = malloc(n * sizeof(size_t));
	comp = malloc(n * sizeof(size_t));
	seen = calloc(n, 1);
	if (!stack || !comp || !seen) {
		rc = -ENOMEM;
		goto out;
	}
	for (size_t s = 0; s < n; s++) {
		if (seen[s] || S[s] != val)
			continue;
		size_t sp = 0, nc = 0;
		bool border = false;
		stack[sp++] = s;
		seen[s] = 1;
		while (sp) {
			size_t q = stack[--sp], x = q % W, y = q / W;
			comp[nc++] = q;
			if (x == 0 || y == 0 || x == W - 1 || y == H - 1)
				border = true;
			size_t nb[4];
			int m = 0;
			if (x > 0)
				nb[m++] = q - 1;
			if (x + 1 < W)
				nb[m++] = q + 1;
			if (y > 0)
				nb[m++] = q - W;
			if (y + 1 < H)
				nb[m++] = q + W;
			for (int i = 0; i < m; i++)
				if (!seen[nb[i]] && S[nb[i]] == val) {
					seen[nb[i]] = 1;
					stack[sp++] = nb[i];
				}
		}
		if (!(val == 0 && border) && nc < limit) {
			for (size_t i = 0; i < nc; i++)
				S[comp[i]] = 1 - val;
			*flipped += nc;
		}
	}
out:
	free(stack);
	free(comp);
	free(seen);
	return rc;
}

int alpha_fit(const struct vt_image *obs, const struct vt_image *ref, size_t K,
	      const struct alpha_opts *o, struct alpha_result *res, struct vt_err *err)
{
	struct alpha_opts def;
	float *S = NULL;
	int rc;

	memset(res, 0, sizeof(*res));
	if (!o) {
		alpha_opts_default(&def);
		o = &def;
	}
	if (K < 2)
		return vt_errf(err, -VT_EMISSING,
			       "alpha: %zu backdrop(s); at least 2 with references are needed", K);
	size_t W = obs[0].width, H = obs[0].height;
	for (size_t k = 0; k < K; k++)
		if (obs[k].width != W || obs[k].height != H || ref[k].width != W ||
		    ref[k].height != H || obs[k].channels != 3 || ref[k].channels != 3)
			return vt_errf(err, -VT_EFORMAT,
				       "alpha: backdrop %zu or its reference is not %zux%zu RGB", k, W, H);
	if ((rc = img_alloc(&res->alpha, W, H, 2, err)) || (rc = img_alloc(&res->fg, W, H, 3, err)) ||
	    (rc = img_alloc(&res->raw, W, H, 1, err)))
		goto fail;
	size_t n = W * H;
	S = malloc(n * sizeof(float));
	if (!S) {
		rc = -ENOMEM;
		goto fail;
	}
	for (size_t p = 0; p < n; p++) {
		float a, F[3];
		bool unexplained;
		fit_pixel(obs, ref, K, p, o, &a, F, &unexplained);
		res->raw.data[p] = a;
		S[p] = a > o->alpha_t || unexplained ? 1.0f : 0.0f;
	}
	if ((rc = flip_small(S, W, H, 1.0f, o->n_speck, &res->n_removed)) ||
	    (rc = flip_small(S, W, H, 0.0f, o->n_e, &res->n_filled)))
		goto fail;
	for (size_t p = 0; p < n; p++) {
		size_t x = p % W, y = p / W;
		float a = 0;
		if (S[p] > 0.5f) {
			bool inside = (x == 0 || S[p - 1] > 0.5f) && (x + 1 == W || S[p + 1] > 0.5f) &&
				      (y == 0 || S[p - W] > 0.5f) && (y + 1 == H || S[p + W] > 0.5f);
			a = inside ? 1.0f : fmaxf(res->raw.data[p], (float)o->alpha_t);
			res->n_object++;
		}
		res->alpha.data[2 * p] = a;
		res->alpha.data[2 * p + 1] = S[p];
		/* F with the final alpha: mean_k(C - (1 - alpha) B) */
		for (int c = 0; c < 3; c++) {
			double mc = 0, mb = 0;
			size_t cnt = 0;
			for (size_t k = 0; k < K; k++) {
				double C = obs[k].data[3 * p + c], B = ref[k].data[3 * p + c];
				if (isfinite(C) && isfinite(B))
					mc += C, mb += B, cnt++;
			}
			double f = cnt ? (mc - (1 - a) * mb) / (double)cnt : 0;
			res->fg.data[3 * p + c] = (float)fmax(f, 0);
		}
	}
	free(S);
	return 0;
fail:
	free(S);
	alpha_result_free(res);
	return rc;
}

int alpha_run(const struct capture_set *cs, const struct alpha_opts *o,
	      struct alpha_result *res, struct vt_err *err)
{
	size_t *idx = NULL, K = cs_select(cs, CS_BACKDROP, &idx);
	struct vt_image *obs = NULL, *ref = NULL;
	int rc = 0;

	memset(res, 0, sizeof(*res));
	if (K < 2) {
		free(idx);
		return vt_errf(err, -VT_EMISSING,
			       "alpha: capture set %s has %zu backdrop image(s); at least 2 needed",
			       cs->dir, K);
	}
	obs = calloc(K, sizeof(*obs));
	ref = calloc(K, sizeof(*ref));
	if (!obs || !ref) {
		rc = -ENOMEM;
		goto out;
	}
	for (size_t k = 0; k < K; k++) {
		const struct cs_image *im = &cs->image[idx[k]];
		struct cs_image r = *im;
		if (!im->reference[0]) {
			rc = vt_errf(err, -VT_EMISSING, "alpha: backdrop %s has no reference image",
				     im->file);
			goto out;
		}
		snprintf(r.file, sizeof(r.file), "%s", im->reference);
		if ((rc = cs_read_image(cs, im, &obs[k], err)) ||
		    (rc = cs_read_image(cs, &r, &ref[k], err)))
			goto out;
	}
	rc = alpha_fit(obs, ref, K, o, res, err);
out:
	for (size_t k = 0; obs && ref && k < K; k++) {
		img_free(&obs[k]);
		img_free(&ref[k]);
	}
	free(obs);
	free(ref);
	free(idx);
	return rc;
}

double alpha_iou(const struct vt_image *a, size_t ca, const struct vt_image *b, size_t cb,
		 double thr)
{
	size_t inter = 0, uni = 0, n = a->width * a->height;
	if (a->width != b->width || a->height != b->height)
		return 0;
	for (size_t p = 0; p < n; p++) {
		bool x = a->data[p * a->channels + ca] > thr, y = b->data[p * b->channels + cb] > thr;
		inter += x && y;
		uni += x || y;
	}
	return uni ? (double)inter / (double)uni : 1.0;
}
