#include "render/relight.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define DEG (VT_PI / 180.0)

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* Whether direction d from c meets the monitor's rectangle (lab frame at turntable tt). */
static bool sees_monitor(const struct rig_monitor *m, double tt, struct vec3 c, struct vec3 d)
{
	struct vec3 o, u, v;
	rig_monitor_frame(m, tt, &o, &u, &v);
	struct vec3 n = v3_cross(u, v);
	double den = v3_dot(d, n);
	if (fabs(den) < 1e-12)
		return false;
	double t = v3_dot(v3_sub(o, c), n) / den;
	if (t <= 0)
		return false;
	struct vec3 q = v3_sub(v3_madd(c, d, t), o);
	double a = v3_dot(q, u) / m->pitch_mm, b = v3_dot(q, v) / m->pitch_mm;
	return a >= 0 && a <= (double)m->width_px && b >= 0 && b <= (double)m->height_px;
}

int relight_weights(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		    const struct env_map *env, double render_tt_deg, unsigned flags, double *w,
		    struct vt_err *err)
{
	size_t n = pca->n_images;
	struct vec3 *dir = NULL;
	double *omega = NULL, *nn = NULL, *cell = NULL;
	int rc = 0;

	if (!n || !pca->light || !pca->rotation_deg)
		return vt_errf(err, -VT_EMISSING, "relight: the PCA model records no light images");
	if (!env || !env->n_levels)
		return vt_errf(err, -VT_EMISSING, "relight: no environment map");
	dir = calloc(n, sizeof(*dir));
	omega = calloc(n, sizeof(double));
	nn = calloc(n, sizeof(double));
	cell = calloc(3 * n, sizeof(double));
	if (!dir || !omega || !nn || !cell) {
		rc = -ENOMEM;
		goto out;
	}
	struct mat3 rot = m3_rot_z((render_tt_deg - view_tt_deg) * DEG);
	struct mat3 back_rot = m3_rot_z((view_tt_deg - render_tt_deg) * DEG);
	bool skip_back = (flags & RELIGHT_SKIP_BACK) && rig->n_monitors > RIG_BACK;
	bool skip_bottom = (flags & RELIGHT_SKIP_BOTTOM) && rig->n_monitors > RIG_BOTTOM;
	struct vec3 centre = v3(0, 0, rig->light_arc_z0_mm);
	for (size_t j = 0; j < n; j++) {
		int L = pca->light[j];
		if (L < 0 || (size_t)L >= rig->n_lights) {
			rc = vt_errf(err, -VT_ERANGE, "relight: image %zu: light %d is not in the rig", j, L);
			goto out;
		}
		const struct rig_light *lt = &rig->light[L];
		struct vec3 pos = rig_light_position(rig, (size_t)L, pca->rotation_deg[j]);
		dir[j] = m3_apply(&rot, v3_norm(v3_sub(pos, centre)));
		double s = lt->distance_mm > 0 ? fmin(1, lt->radius_mm / lt->distance_mm) : 0;
		omega[j] = 2 * VT_PI * (1 - sqrt(1 - s * s));
	}
	/* the cell radius: median nearest-neighbour angle between light directions */
	for (size_t j = 0; j < n; j++) {
		double best = VT_PI;
		for (size_t i = 0; i < n; i++) {
			if (i == j)
				continue;
			double a = acos(fmax(-1, fmin(1, v3_dot(dir[i], dir[j]))));
			if (a > 1e-6)
				best = fmin(best, a);
		}
		nn[j] = best;
	}
	qsort(nn, n, sizeof(double), cmp_double);
	double cap = fmax(10 * DEG, n > 1 ? nn[n / 2] : 30 * DEG);
	double cos_cap = cos(cap);
	size_t l = 0;
	while (l + 1 < env->n_levels && env->level[l].height > 32)
		l++;
	const struct vt_image *im = &env->level[l];
	double du = 2 * VT_PI / (double)im->width, dv = VT_PI / (double)im->height;
	for (size_t y = 0; y < im->height; y++) {
		double polar = ((double)y + 0.5) * dv, sp = sin(polar), cp = cos(polar);
		for (size_t x = 0; x < im->width; x++) {
			double az = ((double)x + 0.5) * du - VT_PI;
			struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
			size_t best = 0;
			double bd = -2;
			for (size_t j = 0; j < n; j++) {
				double c = v3_dot(d, dir[j]);
				if (c > bd)
					bd = c, best = j;
			}
			if (bd < cos_cap)
				continue;
			if (skip_back &&
			    sees_monitor(&rig->mon[RIG_BACK], view_tt_deg, centre, m3_apply(&back_rot, d)))
				continue;
			if (skip_bottom &&
			    sees_monitor(&rig->mon[RIG_BOTTOM], view_tt_deg, centre, m3_apply(&back_rot, d)))
				continue;
			const float *p = img_px(im, x, y);
			double dom = du * dv * sp;
			for (int c = 0; c < 3; c++)
				cell[3 * best + c] += p[c] * dom;
		}
	}
	for (size_t j = 0; j < n; j++) {
		const struct rig_light *lt = &rig->light[pca->light[j]];
		for (int c = 0; c < 3; c++) {
			double denom = lt->radiance[c] * omega[j];
			w[3 * j + c] = denom > 0 ? cell[3 * j + c] / denom : 0;
		}
	}
out:
	free(dir);
	free(omega);
	free(nn);
	free(cell);
	return rc;
}

int relight_view(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		 const struct env_map *env, double render_tt_deg, unsigned flags, struct vt_image *out,
		 struct vt_err *err)
{
	double *w;
	int rc;

	memset(out, 0, sizeof(*out));
	if (!pca->n_images)
		return vt_errf(err, -VT_EMISSING, "relight: the PCA model holds no image");
	w = calloc(3 * (size_t)pca->n_images, sizeof(double));
	if (!w)
		return -ENOMEM;
	rc = relight_weights(rig, pca, view_tt_deg, env, render_tt_deg, flags, w, err);
	if (!rc)
		rc = pca_relight(pca, w, out, err);
	free(w);
	return rc;
}
