#include "render/relight_mirror.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

double rmirror_fresnel(double ci, double eta)
{
	ci = fmin(1, fmax(0, ci));
	double st2 = (1 - ci * ci) / (eta * eta);
	if (st2 >= 1)
		return 1;
	double ct = sqrt(1 - st2);
	double rs = (ci - eta * ct) / (ci + eta * ct), rp = (ct - eta * ci) / (ct + eta * ci);
	return 0.5 * (rs * rs + rp * rp);
}

/* n turned towards -d; the incidence cosine */
static double face(struct vec3 d, struct vec3 *n)
{
	double ci = -v3_dot(d, *n);
	if (ci < 0) {
		*n = v3_neg(*n);
		ci = -ci;
	}
	return ci;
}

int rmirror_map(const struct env_map *env, const struct cov *cov, struct env_map *out, struct vt_err *err)
{
	const struct vt_image *l0 = &env->level[0];
	size_t f = 1;
	while (l0->height / (2 * f) >= RMIRROR_MAP_ROWS && l0->width % (2 * f) == 0 && l0->height % (2 * f) == 0)
		f *= 2;
	size_t w = l0->width / f, h = l0->height / f;
	struct vt_image box = { 0 };
	uint8_t *label = malloc(w * h);
	int rc = label ? img_alloc(&box, w, h, 3, err) : -ENOMEM;
	memset(out, 0, sizeof(*out));
	/* level 0 averaged over each texel of the smaller map (not a pyramid level, whose blur
	 * reaches across the mask's edge), then the texels outside Omega_l black */
	if (!rc) {
		cov_label_map(cov, w, h, label);
		for (size_t y = 0; y < h; y++)
			for (size_t x = 0; x < w; x++) {
				if (label[y * w + x] != COV_LIGHTS)
					continue;
				double acc[3] = { 0, 0, 0 };
				for (size_t b = 0; b < f; b++)
					for (size_t a = 0; a < f; a++) {
						const float *p = img_px(l0, x * f + a, y * f + b);
						for (int c = 0; c < 3; c++)
							acc[c] += p[c];
					}
				for (int c = 0; c < 3; c++)
					img_px(&box, x, y)[c] = (float)(acc[c] / (double)(f * f));
			}
		rc = env_init(out, &box, err);
	}
	img_free(&box);
	free(label);
	return rc;
}

bool rmirror_light(const struct env_map *masked, const struct cov *cov, const struct mat3 *to_lab, struct vec3 d,
		   struct vec3 n, double sigma, double eta, double rgb[3])
{
	rgb[0] = rgb[1] = rgb[2] = 0;
	double c = face(d, &n);
	struct vec3 r = m3_apply(to_lab, v3_madd(d, n, 2 * c));
	if (cov_classify(cov, r) != COV_LIGHTS)
		return false;
	struct env_lobe g = { .centre = r, .sigma_major = sigma, .sigma_minor = sigma };
	env_gauss(masked, &g, rgb);
	double f = rmirror_fresnel(c, eta);
	for (int k = 0; k < 3; k++)
		rgb[k] *= f;
	return true;
}
