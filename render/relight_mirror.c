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
	struct vt_image masked = { 0 };
	uint8_t *label = malloc(l0->width * l0->height);
	int rc = label ? 0 : -ENOMEM;
	memset(out, 0, sizeof(*out));
	if (!rc) {
		cov_label_map(cov, l0->width, l0->height, label);
		rc = cov_mask_map(l0, label, 1u << COV_LIGHTS, &masked, err);
	}
	if (!rc)
		rc = env_init(out, &masked, err);
	img_free(&masked);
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
