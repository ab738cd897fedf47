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
			struct vt_image *img, struct vt_image *var, size_t *n_flagged,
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
	bool want_var = var && nv == 3;
	size_t nc = want_var ? 7 : 4;
	if ((rc = exrio_read(path, names, nc, &four, err)))
		return rc;
	if (four.width != cs->width || four.height != cs->height) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: %zux%zu, but the capture set is %zux%zu", path,
			     four.width, four.height, cs->width, cs->height);
		img_free(&four);
		return rc;
	}
	if ((rc = img_alloc(img, four.width, four.height, 3, err)) ||
	    (want_var && (rc = img_alloc(var, four.width, four.height, 3, err)))) {
		img_free(&four);
		img_free(img);
		return rc;
	}
	for (size_t p = 0; p < four.width * four.height; p++) {
		const float *f = four.data + nc * p;
		bool sat = ((int)f[3] & HDR_SATURATED) != 0;
		for (int c = 0; c < 3; c++) {
			img->data[3 * p + c] = sat ? NAN : f[c];
			if (want_var)
				var->data[3 * p + c] = f[4 + c];
		}
		*n_flagged += sat;
	}
	img_free(&four);
	return 0;
}

int alpha_run(const struct capture_set *cs, const struct alpha_opts *o,
	      struct alpha_result *res, struct vt_err *err)
{
	size_t *idx = NULL, K = cs_select(cs, CS_BACKDROP, &idx), n_flagged = 0;
	struct vt_image *obs = NULL, *ref = NULL, *vobs = NULL, *vref = NULL;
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
	vobs = calloc(K, sizeof(*vobs));
	vref = calloc(K, sizeof(*vref));
	if (!obs || !ref || !vobs || !vref) {
		rc = -ENOMEM;
		goto out;
	}
	bool all_var = o->use_variance;
	for (size_t k = 0; k < K; k++) {
		const struct cs_image *im = &cs->image[idx[k]];
		struct cs_image r = *im;
		if (!im->reference[0]) {
			rc = vt_errf(err, -VT_EMISSING, "alpha: backdrop %s has no reference image",
				     im->file);
			goto out;
		}
		snprintf(r.file, sizeof(r.file), "%s", im->reference);
		if ((rc = read_flagged(cs, im, &obs[k], &vobs[k], &n_flagged, err)) ||
		    (rc = read_flagged(cs, &r, &ref[k], &vref[k], &n_flagged, err)))
			goto out;
		all_var = all_var && vobs[k].data && vref[k].data;
	}
	if (!(rc = all_var ? alpha_fit_var(obs, ref, vobs, vref, K, o, res, err)
			   : alpha_fit(obs, ref, K, o, res, err)))
		res->n_flagged = n_flagged;
out:
	for (size_t k = 0; obs && ref && vobs && vref && k < K; k++) {
		img_free(&obs[k]);
		img_free(&ref[k]);
		img_free(&vobs[k]);
		img_free(&vref[k]);
	}
	free(obs);
	free(ref);
	free(vobs);
	free(vref);
	free(idx);
	return rc;
}
