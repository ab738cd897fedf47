#include "render/coverage.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define DEG (VT_PI / 180.0)

const char *const cov_part_name[COV_N_PARTS] = { "back", "bottom", "lights", "none" };

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

int cov_init(const struct rig *rig, double tt_deg, const struct vec3 *centre, const int *light,
	     const double *rotation_deg, size_t n, struct cov *c, struct vt_err *err)
{
	memset(c, 0, sizeof(*c));
	c->centre = centre ? *centre : v3(0, 0, rig->light_arc_z0_mm);
	for (int m = 0; m < 2; m++) {
		if ((size_t)m >= rig->n_monitors)
			continue;
		const struct rig_monitor *mon = &rig->mon[m];
		rig_monitor_frame(mon, tt_deg, &c->mon_o[m], &c->mon_u[m], &c->mon_v[m]);
		c->mon_w_mm[m] = (double)mon->width_px * mon->pitch_mm;
		c->mon_h_mm[m] = (double)mon->height_px * mon->pitch_mm;
	}
	if (!n)
		return 0;
	c->light = calloc(n, sizeof(*c->light));
	double *nn = calloc(n, sizeof(double));
	if (!c->light || !nn) {
		free(nn);
		cov_free(c);
		return -ENOMEM;
	}
	for (size_t i = 0; i < n; i++) {
		if (light[i] < 0 || (size_t)light[i] >= rig->n_lights) {
			free(nn);
			cov_free(c);
			return vt_errf(err, -VT_ERANGE, "coverage: light %d is not in the rig", light[i]);
		}
		c->light[i] = v3_norm(
			v3_sub(rig_light_position(rig, (size_t)light[i], rotation_deg[i]), c->centre));
	}
	c->n_lights = n;
	/* the cell radius of render/relight.c: median nearest-neighbour angle, >= 10 deg */
	for (size_t j = 0; j < n; j++) {
		double best = VT_PI;
		for (size_t i = 0; i < n; i++) {
			double a = acos(fmax(-1, fmin(1, v3_dot(c->light[i], c->light[j]))));
			if (i != j && a > 1e-6)
				best = fmin(best, a);
		}
		nn[j] = best;
	}
	qsort(nn, n, sizeof(double), cmp_double);
	c->cap_rad = fmax(10 * DEG, n > 1 ? nn[n / 2] : 30 * DEG);
	free(nn);
	return 0;
}

void cov_free(struct cov *c)
{
	if (!c)
		return;
	free(c->light);
	c->light = NULL;
	c->n_lights = 0;
}

/* Distance along c + t d (t > 0) to the rectangle o + [0, w] u + [0, h] v, or INFINITY. */
static double rect_t(struct vec3 c, struct vec3 d, struct vec3 o, struct vec3 u, struct vec3 v,
		     double w_mm, double h_mm)
{
	struct vec3 n = v3_cross(u, v);
	double den = v3_dot(d, n);
	if (!(w_mm > 0) || fabs(den) < 1e-12)
		return INFINITY;
	double t = v3_dot(v3_sub(o, c), n) / den;
	if (!(t > 0))
		return INFINITY;
	struct vec3 q = v3_sub(v3_madd(c, d, t), o);
	double a = v3_dot(q, u), b = v3_dot(q, v);
	return a >= 0 && a <= w_mm && b >= 0 && b <= h_mm ? t : INFINITY;
}

enum cov_part cov_classify(const struct cov *c, struct vec3 d)
{
	double tb = rect_t(c->centre, d, c->mon_o[0], c->mon_u[0], c->mon_v[0], c->mon_w_mm[0],
			   c->mon_h_mm[0]);
	double tm = rect_t(c->centre, d, c->mon_o[1], c->mon_u[1], c->mon_v[1], c->mon_w_mm[1],
			   c->mon_h_mm[1]);
	if (isfinite(tb) || isfinite(tm))
		return tb <= tm ? COV_BACK : COV_BOTTOM;
	double cos_cap = cos(c->cap_rad);
	for (size_t i = 0; i < c->n_lights; i++)
		if (v3_dot(d, c->light[i]) >= cos_cap)
			return COV_LIGHTS;
	return COV_NONE;
}

void cov_label_map(const struct cov *c, size_t w, size_t h, uint8_t *label)
{
	for (size_t y = 0; y < h; y++) {
		double po = ((double)y + 0.5) / (double)h * VT_PI, sp = sin(po), cp = cos(po);
		for (size_t x = 0; x < w; x++) {
			double az = ((double)x + 0.5) / (double)w * 2 * VT_PI - VT_PI;
			label[y * w + x] = (uint8_t)cov_classify(c, v3(sp * cos(az), sp * sin(az), cp));
		}
	}
}

int cov_mask_map(const struct vt_image *env, const uint8_t *label, unsigned part_mask,
		 struct vt_image *out, struct vt_err *err)
{
	int rc = img_alloc(out, env->width, env->height, env->channels, err);
	if (rc)
		return rc;
	size_t n = env->width * env->height;
	for (size_t i = 0; i < n; i++)
		if (part_mask & (1u << label[i]))
			memcpy(out->data + i * env->channels, env->data + i * env->channels,
			       env->channels * sizeof(float));
	return 0;
}
