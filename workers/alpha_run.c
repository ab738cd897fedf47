/* alpha_run — the alpha stage over a capture set (alpha_run.h). */
#include "workers/alpha_run.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/exrio.h"
#include "workers/hdr.h"

/*
 * A capture as RGB radiance; if the EXR carries the HDR merge's "flags"
 * channel (lib/capture_set.h), samples flagged HDR_SATURATED become NAN: the
 * fit leaves them out. *n_flagged counts them.
 */
static int read_flagged(const struct capture_set *cs, const struct cs_image *im,
			struct vt_image *img, struct vt_image *all, size_t *n_flagged,
			struct vt_err *err)
{
	static const char *const names[7] = { "R", "G", "B", "flags", "variance.R", "variance.G",
					      "variance.B" };
	struct exrio_info info;
	struct vt_image four = { 0 };
	char path[PATH_MAX + 200];
	bool flags = false;
	int nv = 0, rc;

	if (im->linear_png)
		return cs_read_image(cs, im, img, err);
	cs_path(cs, im->file, path, sizeof(path));
	if ((rc = exrio_info(path, &info, err)))
		return rc;
	for (size_t i = 0; i < info.n_channels; i++) {
		flags |= !strcmp(info.channel[i], "flags");
		for (int j = 4; j < 7; j++)
			nv += !strcmp(info.channel[i], names[j]);
	}
	if (!flags)
		return cs_read_image(cs, im, img, err);
	bool want_var = all && nv == 3;
	size_t nc = want_var ? 7 : 4;
	if ((rc = exrio_read(path, names, nc, &four, err)))
		return rc;
	if (four.width != cs->width || four.height != cs->height) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: %zux%zu, but the capture set is %zux%zu", path,
			     four.width, four.height, cs->width, cs->height);
		img_free(&four);
		return rc;
	}
	if ((rc = img_alloc(img, four.width, four.height, 3, err))) {
		img_free(&four);
		return rc;
	}
	for (size_t p = 0; p < four.width * four.height; p++) {
		const float *f = four.data + nc * p;
		bool sat = ((int)f[3] & HDR_SATURATED) != 0;
		for (int c = 0; c < 3; c++)
			img->data[3 * p + c] = sat ? NAN : f[c];
		*n_flagged += sat;
	}
	if (want_var)
		*all = four; /* the caller reads the variance from it and frees it */
	else
		img_free(&four);
	return 0;
}

int alpha_run(const struct capture_set *cs, const struct alpha_opts *o,
	      struct alpha_result *res, struct vt_err *err)
{
	size_t *idx = NULL, K = cs_select(cs, CS_BACKDROP, &idx), n_flagged = 0;
	struct vt_image *obs = NULL, *ref = NULL;
	size_t n = (size_t)cs->width * cs->height;
	double *s = NULL;
	uint32_t *m = NULL;
	float *Ns = NULL;
	struct alpha_opts def;
	int rc = 0;

	if (!o) {
		alpha_opts_default(&def);
		o = &def;
	}

	memset(res, 0, sizeof(*res));
	if (K < 2) {
		free(idx);
		return vt_errf(err, -VT_EMISSING,
			       "alpha: capture set %s has %zu backdrop image(s); at least 2 needed",
			       cs->dir, K);
	}
	obs = calloc(K, sizeof(*obs));
	ref = calloc(K, sizeof(*ref));
	bool all_var = o->use_variance;
	if (all_var) { /* the sensor's noise, summed pair by pair (no variance image kept) */
		s = calloc(n, sizeof(double));
		m = calloc(n, sizeof(uint32_t));
		Ns = malloc(n * sizeof(float));
	}
	if (!obs || !ref || (all_var && (!s || !m || !Ns))) {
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
		/* without the variance (--no-variance) its channels are not read either */
		struct vt_image ao = { 0 }, ar = { 0 };
		if (!(rc = read_flagged(cs, im, &obs[k], all_var ? &ao : NULL, &n_flagged, err)) &&
		    !(rc = read_flagged(cs, &r, &ref[k], all_var ? &ar : NULL, &n_flagged, err))) {
			all_var = all_var && ao.data && ar.data;
			if (all_var && (obs[k].width * obs[k].height != n ||
					ref[k].width * ref[k].height != n))
				rc = vt_errf(err, -VT_EFORMAT, "alpha: backdrop %s or its reference is not "
					     "the capture set's size", im->file);
			else if (all_var) /* variance.R/G/B: channels 4..6 of R, G, B, flags, variance */
				alpha_noise_add(&obs[k], &ref[k], ao.data + 4, 7, ar.data + 4, 7, s, m);
		}
		img_free(&ao);
		img_free(&ar);
		if (rc)
			goto out;
	}
	if (all_var)
		alpha_noise_finish(s, m, n, Ns);
	if (!(rc = alpha_fit_noise(obs, ref, K, all_var ? Ns : NULL, o, res, err)))
		res->n_flagged = n_flagged;
out:
	for (size_t k = 0; obs && ref && k < K; k++) {
		img_free(&obs[k]);
		img_free(&ref[k]);
	}
	free(obs);
	free(ref);
	free(s);
	free(m);
	free(Ns);
	free(idx);
	return rc;
}
