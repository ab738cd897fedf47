#include "render/relight.h"
#include "render/relight_lobe.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "lib/parallel.h"

#define DEG (VT_PI / 180.0)

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* The cells' radius: the median nearest-neighbour angle between light directions, >= 10 deg. */
static double cell_cap(const struct vec3 *dir, size_t n, double *nn)
{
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
	return fmax(10 * DEG, n > 1 ? nn[n / 2] : 30 * DEG);
}

/* A monitor's rectangle in the lab frame at one turntable angle. */
struct mon_rect {
	struct vec3 o, u, v, n;
	double w_px, h_px, pitch;
};

static void mon_rect(const struct rig_monitor *m, double tt, struct mon_rect *r)
{
	rig_monitor_frame(m, tt, &r->o, &r->u, &r->v);
	r->n = v3_cross(r->u, r->v);
	r->w_px = (double)m->width_px;
	r->h_px = (double)m->height_px;
	r->pitch = m->pitch_mm;
}

/* Whether direction d from c meets the rectangle. */
static bool sees_monitor(const struct mon_rect *m, struct vec3 c, struct vec3 d)
{
	double den = v3_dot(d, m->n);
	if (fabs(den) < 1e-12)
		return false;
	double t = v3_dot(v3_sub(m->o, c), m->n) / den;
	if (t <= 0)
		return false;
	struct vec3 q = v3_sub(v3_madd(c, d, t), m->o);
	double a = v3_dot(q, m->u) / m->pitch, b = v3_dot(q, m->v) / m->pitch;
	return a >= 0 && a <= m->w_px && b >= 0 && b <= m->h_px;
}

/* The map level the lights are reduced at (RELIGHT_MAP_ROWS). */
static const struct vt_image *cell_level(const struct env_map *env)
{
	size_t l = 0;
	while (l + 1 < env->n_levels && env->level[l].height > RELIGHT_MAP_ROWS)
		l++;
	return &env->level[l];
}

/*
 * The map at the cells' size, each texel the mean of level 0's texels whose
 * centres fall in it, weighted by solid angle (the pyramid's levels are blurred
 * by its filter: a small sun spreads over neighbouring cells and monitors).
 */
static const struct vt_image *cell_map(const struct env_map *env, struct relight_cells *c)
{
	const struct vt_image *lv = cell_level(env), *l0 = &env->level[0];
	if (lv == l0)
		return lv;
	if (c->red.data && c->red_env == env->id && env->id && c->red.width == lv->width &&
	    c->red.height == lv->height)
		return &c->red;
	img_free(&c->red);
	double *acc = calloc(4 * lv->width * lv->height, sizeof(double));
	if (!acc || img_alloc(&c->red, lv->width, lv->height, 3, NULL)) {
		free(acc);
		img_free(&c->red);
		return lv;
	}
	for (size_t y = 0; y < l0->height; y++) {
		double dom = sin(((double)y + 0.5) * VT_PI / (double)l0->height);
		size_t cy = (size_t)(((double)y + 0.5) * (double)lv->height / (double)l0->height);
		for (size_t x = 0; x < l0->width; x++) {
			size_t cx = (size_t)(((double)x + 0.5) * (double)lv->width / (double)l0->width);
			double *a = acc + 4 * (cy * lv->width + cx);
			const float *p = img_px(l0, x, y);
			for (int k = 0; k < 3; k++)
				a[k] += dom * p[k];
			a[3] += dom;
		}
	}
	for (size_t t = 0; t < lv->width * lv->height; t++)
		for (int k = 0; k < 3; k++)
			c->red.data[3 * t + (size_t)k] = acc[4 * t + 3] > 0 ? (float)(acc[4 * t + (size_t)k] / acc[4 * t + 3]) : 0;
	free(acc);
	c->red_env = env->id;
	return &c->red;
}

void relight_cells_free(struct relight_cells *c)
{
	if (!c)
		return;
	free(c->cell);
	free(c->cell_out);
	free(c->tent_j);
	free(c->tent_w);
	free(c->none_g);
	img_free(&c->red);
	free(c->omega);
	free(c->light);
	free(c->rotation);
	memset(c, 0, sizeof(*c));
}

/* Whether c holds the cells for these lights, angles and map size. */
static bool cells_match(const struct relight_cells *c, const struct pca_model *pca, double view_tt,
			double render_tt, unsigned flags, size_t w, size_t h)
{
	if (!c->cell || c->n != pca->n_images || c->view_tt != view_tt || c->render_tt != render_tt ||
	    c->flags != flags || c->w != w || c->h != h)
		return false;
	return !memcmp(c->light, pca->light, c->n * sizeof(int32_t)) &&
	       !memcmp(c->rotation, pca->rotation_deg, c->n * sizeof(float));
}

/*
 * The tent (hat) weights of the cells' texels: the lamps as rows (one per rig
 * light, by elevation from the arc's centre), each row its images by arc
 * rotation. A texel at elevation e and azimuth a (capture frame) is shared
 * linearly between the two rows around e and, within each row, between the
 * two rotations around a - (the light's azimuth): bilinear in (rotation,
 * elevation), so a reflectance smooth in direction is integrated to second
 * order (the box, one lamp per texel, to first). Beyond the first and last
 * row, and across a gap of a row wider than 1.5 x its smallest (the part of
 * the circle the arc did not turn through), a texel goes to the nearer end.
 * Returns false (the box) when the lamps form no such rows: two lights at one
 * elevation, one image twice, or a rotation that is not finite.
 */
#define TENT_MAX_ROWS 32
struct tent_row {
	int32_t light;
	double el, az;          /* the light's elevation and azimuth, degrees */
	size_t m;               /* its images, by rotation in [0, 360) */
	size_t *img;
	double *rot;
	double gmin;            /* the smallest gap between neighbouring rotations */
};

static int cmp_row_el(const void *a, const void *b)
{
	double x = ((const struct tent_row *)a)->el, y = ((const struct tent_row *)b)->el;
	return (x > y) - (x < y);
}

static double wrap360(double a)
{
	a = fmod(a, 360);
	return a < 0 ? a + 360 : a;
}

/* Row r's share of azimuth u (degrees, relative to the light): up to two images. */
static size_t tent_row_at(const struct tent_row *r, double u, size_t img[2], double wt[2])
{
	if (r->m == 1) {
		img[0] = r->img[0], wt[0] = 1;
		return 1;
	}
	for (size_t i = 0; i < r->m; i++) {
		size_t k = (i + 1) % r->m;
		double g = wrap360(r->rot[k] - r->rot[i]), s = wrap360(u - r->rot[i]);
		if (g == 0)
			g = 360;
		if (s > g)
			continue;
		if (g <= 1.5 * r->gmin && g < 180) {
			img[0] = r->img[i], wt[0] = 1 - s / g;
			img[1] = r->img[k], wt[1] = s / g;
			return 2;
		}
		img[0] = s < 0.5 * g ? r->img[i] : r->img[k], wt[0] = 1;
		return 1;
	}
	img[0] = r->img[0], wt[0] = 1; /* not reached: the gaps cover the circle */
	return 1;
}

static bool make_tent(const struct rig *rig, const struct pca_model *pca, const struct mat3 *back_rot,
		      size_t W, size_t H, struct relight_cells *c)
{
	size_t n = pca->n_images, nr = 0;
	struct tent_row row[TENT_MAX_ROWS];
	size_t *img = malloc(n * sizeof(size_t));
	double *rot = malloc(n * sizeof(double));
	bool ok = img && rot;
	/* the rows: distinct lights, each its images by rotation */
	for (size_t j = 0; ok && j < n; j++) {
		size_t r = 0;
		if (!isfinite(pca->rotation_deg[j])) {
			ok = false;
			break;
		}
		while (r < nr && row[r].light != pca->light[j])
			r++;
		if (r == nr) {
			if (nr == TENT_MAX_ROWS) {
				ok = false;
				break;
			}
			const struct rig_light *lt = &rig->light[pca->light[j]];
			row[nr++] = (struct tent_row){ .light = pca->light[j], .el = lt->elevation_deg,
						       .az = lt->azimuth_deg };
		}
		row[r].m++;
	}
	for (size_t r = 0, at = 0; ok && r < nr; r++) {
		row[r].img = img + at;
		row[r].rot = rot + at;
		at += row[r].m;
		row[r].m = 0;
	}
	for (size_t j = 0; ok && j < n; j++) {
		size_t r = 0;
		while (row[r].light != pca->light[j])
			r++;
		size_t i = row[r].m++;
		double a = wrap360(pca->rotation_deg[j]);
		for (; i > 0 && row[r].rot[i - 1] > a; i--) /* insertion by rotation */
			row[r].rot[i] = row[r].rot[i - 1], row[r].img[i] = row[r].img[i - 1];
		row[r].rot[i] = a, row[r].img[i] = j;
	}
	for (size_t r = 0; ok && r < nr; r++) {
		row[r].gmin = 360;
		for (size_t i = 0; i + 1 < row[r].m; i++)
			row[r].gmin = fmin(row[r].gmin, row[r].rot[i + 1] - row[r].rot[i]);
		if (row[r].m > 1)
			row[r].gmin = fmin(row[r].gmin, 360 - row[r].rot[row[r].m - 1] + row[r].rot[0]);
		ok = row[r].gmin > 1e-6;
	}
	if (ok)
		qsort(row, nr, sizeof(row[0]), cmp_row_el);
	for (size_t r = 0; ok && r + 1 < nr; r++)
		ok = row[r + 1].el - row[r].el > 1e-6;
	if (ok) {
		c->tent_j = malloc(4 * W * H * sizeof(int32_t));
		c->tent_w = malloc(4 * W * H * sizeof(float));
		ok = c->tent_j && c->tent_w;
	}
	double du = 2 * VT_PI / (double)W, dv = VT_PI / (double)H;
	for (size_t t = 0; ok && t < W * H; t++) {
		int32_t *tj = c->tent_j + 4 * t;
		float *tw = c->tent_w + 4 * t;
		for (int q = 0; q < 4; q++)
			tj[q] = -1, tw[q] = 0;
		if (c->cell[t] < 0)
			continue;
		double polar = ((double)(t / W) + 0.5) * dv, az = ((double)(t % W) + 0.5) * du - VT_PI;
		struct vec3 d = m3_apply(back_rot, v3(sin(polar) * cos(az), sin(polar) * sin(az), cos(polar)));
		double el = asin(fmax(-1, fmin(1, d.z))) / DEG, a = atan2(d.y, d.x) / DEG;
		size_t r0 = 0, r1 = 0;
		double f = 0;
		if (el >= row[nr - 1].el) {
			r0 = r1 = nr - 1;
		} else if (el > row[0].el) {
			while (r1 < nr && row[r1].el < el)
				r1++;
			r0 = r1 - 1;
			f = (el - row[r0].el) / (row[r1].el - row[r0].el);
		}
		int q = 0;
		for (int side = 0; side < (r0 == r1 ? 1 : 2); side++) {
			const struct tent_row *rw = &row[side ? r1 : r0];
			double fs = r0 == r1 ? 1 : side ? f : 1 - f, wt[2];
			size_t ii[2], k = tent_row_at(rw, wrap360(a - rw->az), ii, wt);
			for (size_t i = 0; i < k; i++, q++)
				tj[q] = (int32_t)ii[i], tw[q] = (float)(fs * wt[i]);
		}
	}
	if (!ok) {
		free(c->tent_j);
		free(c->tent_w);
		c->tent_j = NULL;
		c->tent_w = NULL;
	}
	free(img);
	free(rot);
	return ok;
}

/* Each texel's light cell (or -1) and the lights' solid angles, into c. */
static int make_cells(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		      double render_tt_deg, unsigned flags, size_t W, size_t H,
		      struct relight_cells *c, struct vt_err *err)
{
	size_t n = pca->n_images;
	struct vec3 *dir = calloc(n, sizeof(*dir));
	double *nn = calloc(n, sizeof(double));
	int rc = 0;

	double *keep_g = c->none_g;
	unsigned long long keep_env = c->none_env, keep_red_env = c->red_env;
	struct vt_image keep_red = c->red;
	c->none_g = NULL; /* the map's table and reduction do not depend on the cells: kept */
	memset(&c->red, 0, sizeof(c->red));
	relight_cells_free(c);
	c->none_g = keep_g;
	c->none_env = keep_env;
	c->red = keep_red;
	c->red_env = keep_red_env;
	c->cell = malloc(W * H * sizeof(int32_t));
	c->cell_out = malloc(W * H * sizeof(int32_t));
	c->light = malloc(n * sizeof(int32_t));
	c->rotation = malloc(n * sizeof(float));
	c->omega = calloc(n, sizeof(double));
	if (!dir || !nn || !c->cell || !c->cell_out || !c->light || !c->rotation || !c->omega) {
		rc = -ENOMEM;
		goto out;
	}
	struct mat3 rot = m3_rot_z((render_tt_deg - view_tt_deg) * DEG);
	struct mat3 back_rot = m3_rot_z((view_tt_deg - render_tt_deg) * DEG);
	bool skip_back = (flags & RELIGHT_SKIP_BACK) && rig->n_monitors > RIG_BACK;
	bool skip_bottom = (flags & RELIGHT_SKIP_BOTTOM) && rig->n_monitors > RIG_BOTTOM;
	struct mon_rect mb, mm;
	if (skip_back)
		mon_rect(&rig->mon[RIG_BACK], view_tt_deg, &mb);
	if (skip_bottom)
		mon_rect(&rig->mon[RIG_BOTTOM], view_tt_deg, &mm);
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
		c->omega[j] = 2 * VT_PI * (1 - sqrt(1 - s * s));
	}
	double cap = cell_cap(dir, n, nn);
	double cos_cap = cos(cap);
	double du = 2 * VT_PI / (double)W, dv = VT_PI / (double)H;
	for (size_t y = 0; y < H; y++) {
		double polar = ((double)y + 0.5) * dv, sp = sin(polar), cp = cos(polar);
		for (size_t x = 0; x < W; x++) {
			double az = ((double)x + 0.5) * du - VT_PI;
			struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
			int32_t best = -1;
			double bd = -2;
			for (size_t j = 0; j < n; j++) {
				double cj = v3_dot(d, dir[j]);
				if (cj > bd)
					bd = cj, best = (int32_t)j;
			}
			int32_t out = -1;
			if ((skip_back && sees_monitor(&mb, centre, m3_apply(&back_rot, d))) ||
			    (skip_bottom && sees_monitor(&mm, centre, m3_apply(&back_rot, d))))
				best = -1;
			else if (bd < cos_cap)
				out = best, best = -1;
			c->cell[y * W + x] = best;
			c->cell_out[y * W + x] = out;
		}
	}
	if (!(flags & RELIGHT_BOX))
		make_tent(rig, pca, &back_rot, W, H, c); /* false: the box */
	memcpy(c->light, pca->light, n * sizeof(int32_t));
	memcpy(c->rotation, pca->rotation_deg, n * sizeof(float));
	c->n = n;
	c->view_tt = view_tt_deg;
	c->render_tt = render_tt_deg;
	c->flags = flags;
	c->w = W;
	c->h = H;
out:
	free(dir);
	free(nn);
	if (rc)
		relight_cells_free(c);
	return rc;
}

int relight_weights_cached(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
			   const struct env_map *env, double render_tt_deg, unsigned flags,
			   struct relight_cells *cache, double *w, struct vt_err *err)
{
	return relight_weights_split(rig, pca, view_tt_deg, env, render_tt_deg, flags, cache, w, NULL, err);
}

int relight_weights_split(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
			  const struct env_map *env, double render_tt_deg, unsigned flags,
			  struct relight_cells *cache, double *w, double *w_out, struct vt_err *err)
{
	size_t n = pca->n_images;
	struct relight_cells local = { 0 };
	struct relight_cells *c = cache ? cache : &local;
	int rc = 0;

	if (!n || !pca->light || !pca->rotation_deg)
		return vt_errf(err, -VT_EMISSING, "relight: the PCA model records no light images");
	if (!env || !env->n_levels)
		return vt_errf(err, -VT_EMISSING, "relight: no environment map");
	const struct vt_image *im = cell_map(env, c);
	if (!cells_match(c, pca, view_tt_deg, render_tt_deg, flags, im->width, im->height) &&
	    (rc = make_cells(rig, pca, view_tt_deg, render_tt_deg, flags, im->width, im->height, c, err)))
		return rc;
	double *cell = calloc(6 * n, sizeof(double)), *cell_out = cell + 3 * n;
	if (!cell) {
		relight_cells_free(&local);
		return -ENOMEM;
	}
	double du = 2 * VT_PI / (double)im->width, dv = VT_PI / (double)im->height;
	for (size_t y = 0; y < im->height; y++) {
		double dom = du * dv * sin(((double)y + 0.5) * dv);
		for (size_t x = 0; x < im->width; x++) {
			size_t t = y * im->width + x;
			int32_t j = c->cell[t];
			const float *p = img_px(im, x, y);
			if (j >= 0 && c->tent_j) { /* shared between the lamps around it */
				for (int q = 0; q < 4 && c->tent_j[4 * t + q] >= 0; q++)
					for (int k = 0; k < 3; k++)
						cell[3 * (size_t)c->tent_j[4 * t + q] + (size_t)k] +=
							c->tent_w[4 * t + q] * p[k] * dom;
				continue;
			}
			double *acc = cell;
			if (j < 0)
				j = c->cell_out[t], acc = cell_out;
			if (j < 0)
				continue;
			for (int k = 0; k < 3; k++)
				acc[3 * (size_t)j + (size_t)k] += p[k] * dom;
		}
	}
	for (size_t j = 0; j < n; j++) {
		const struct rig_light *lt = &rig->light[pca->light[j]];
		for (int k = 0; k < 3; k++) {
			double denom = lt->radiance[k] * c->omega[j];
			w[3 * j + (size_t)k] = denom > 0 ? cell[3 * j + (size_t)k] / denom : 0;
			if (w_out)
				w_out[3 * j + (size_t)k] = denom > 0 ? cell_out[3 * j + (size_t)k] / denom : 0;
		}
	}
	free(cell);
	relight_cells_free(&local);
	return 0;
}

int relight_weights(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		    const struct env_map *env, double render_tt_deg, unsigned flags, double *w,
		    struct vt_err *err)
{
	return relight_weights_cached(rig, pca, view_tt_deg, env, render_tt_deg, flags, NULL, w, err);
}

/*
 * The Lambertian table's nodes: LT_W azimuths (wrapping) x LT_H polar angles
 * from 0 to pi inclusive (the poles are nodes: a normal straight up is looked
 * up exactly), 15 degrees apart.
 */
#define LT_W 24
#define LT_H 13

static struct vec3 lt_dir(size_t t)
{
	double pol = (double)(t / LT_W) * VT_PI / (LT_H - 1), az = (double)(t % LT_W) * 2 * VT_PI / LT_W;
	return v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
}

/*
 * G_c(u) = sum over every texel of max(0, u . d) E_c(d) dOmega, d in the
 * map's (lab) frame, on the LT_W x LT_H grid of u: the map's light on a unit
 * Lambertian normal u (times rho / pi by the caller's b). A normal in a
 * capture's object frame is looked up turned by R_z(render - view angle).
 * The nodes are shared out between threads (none_nodes) and each node's sum
 * runs over the texels in the same order as the one loop over texels did, so
 * the table is the same bit for bit on any number of threads (test_render/
 * test_relight_none_table); it was 4 ms of one thread under the relighting's
 * lock at the start of every frame whose map is new (shade.h lazy_relit).
 */
#define LT_N (LT_W * LT_H)

struct none_ctx {
	const struct vt_image *im;
	const double *sp, *cp, *dom;    /* per row: sin, cos of the texel centre's polar angle, dOmega */
	const double *ca, *sa;          /* per column: cos, sin of its azimuth */
	double *g;
};

/*
 * Nodes [b, e) of the table. Inner loop over the nodes (vectorised): a node
 * facing away from the texel adds 0 * E dOmega = +0, which leaves its sum as
 * skipping it did; a texel that is not finite takes the branch as before.
 */
static void none_nodes(void *ctx, size_t b, size_t e, int thread)
{
	const struct none_ctx *c = ctx;
	const struct vt_image *im = c->im;
	double nx[LT_N], ny[LT_N], nz[LT_N], g0[LT_N], g1[LT_N], g2[LT_N];
	size_t n = e - b;
	(void)thread;
	for (size_t i = 0; i < n; i++) {
		struct vec3 u = lt_dir(b + i);
		nx[i] = u.x, ny[i] = u.y, nz[i] = u.z;
		g0[i] = g1[i] = g2[i] = 0;
	}
	for (size_t y = 0; y < im->height; y++) {
		double dz = c->cp[y], dom = c->dom[y];
		for (size_t x = 0; x < im->width; x++) {
			double dx = c->sp[y] * c->ca[x], dy = c->sp[y] * c->sa[x];
			const float *p = img_px(im, x, y);
			double p0 = p[0], p1 = p[1], p2 = p[2];
			if (!(isfinite(p0) && isfinite(p1) && isfinite(p2))) {
				for (size_t i = 0; i < n; i++) {
					double cs = nx[i] * dx + ny[i] * dy + nz[i] * dz;
					if (cs > 0) {
						g0[i] += cs * p0 * dom;
						g1[i] += cs * p1 * dom;
						g2[i] += cs * p2 * dom;
					}
				}
				continue;
			}
			for (size_t i = 0; i < n; i++) {
				double cs = nx[i] * dx + ny[i] * dy + nz[i] * dz;
				cs = cs > 0 ? cs : 0;
				g0[i] += cs * p0 * dom;
				g1[i] += cs * p1 * dom;
				g2[i] += cs * p2 * dom;
			}
		}
	}
	for (size_t i = 0; i < n; i++) {
		c->g[3 * (b + i)] = g0[i];
		c->g[3 * (b + i) + 1] = g1[i];
		c->g[3 * (b + i) + 2] = g2[i];
	}
}

int relight_none_table(const struct vt_image *im, int threads, double *g)
{
	double du = 2 * VT_PI / (double)im->width, dv = VT_PI / (double)im->height;
	double *row = malloc((3 * im->height + 2 * im->width) * sizeof(double));
	if (!row)
		return -ENOMEM;
	struct none_ctx c = { im, row, row + im->height, row + 2 * im->height, row + 3 * im->height,
			      row + 3 * im->height + im->width, g };
	for (size_t y = 0; y < im->height; y++) {
		double polar = ((double)y + 0.5) * dv;
		row[y] = sin(polar);
		row[im->height + y] = cos(polar);
		row[2 * im->height + y] = du * dv * sin(polar);
	}
	for (size_t x = 0; x < im->width; x++) {
		double az = ((double)x + 0.5) * du - VT_PI;
		row[3 * im->height + x] = cos(az);
		row[3 * im->height + im->width + x] = sin(az);
	}
	/* chunks of a sixth: two threads balance, and each chunk reads the map once */
	par_for(LT_N, (LT_N + 5) / 6, threads, none_nodes, &c);
	free(row);
	return 0;
}

int relight_map_tables(const struct env_map *env, struct relight_cells *c, int threads)
{
	if (c->none_g && c->none_env == env->id && env->id)
		return 0;
	free(c->none_g);
	c->none_g = malloc(3 * LT_N * sizeof(double));
	c->none_env = env->id;
	int rc = c->none_g ? relight_none_table(cell_map(env, c), threads, c->none_g) : -ENOMEM;
	if (rc) {
		free(c->none_g);
		c->none_g = NULL;
	}
	return rc;
}

/* G_c at unit u, bilinear between the nodes (wrapping in azimuth). */
static double none_lookup(const double *g, struct vec3 u, int k)
{
	double pol = acos(fmax(-1, fmin(1, u.z))), az = atan2(u.y, u.x);
	if (az < 0)
		az += 2 * VT_PI;
	double fx = az / (2 * VT_PI) * LT_W, fy = pol / VT_PI * (LT_H - 1);
	double x0 = floor(fx), y0 = floor(fy), ax = fx - x0, ay = fy - y0, v = 0;
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			long xi = ((long)x0 + i) % LT_W, yi = (long)y0 + j;
			yi = yi >= LT_H ? LT_H - 1 : yi;
			v += (i ? ax : 1 - ax) * (j ? ay : 1 - ay) * g[3 * ((size_t)yi * LT_W + (size_t)xi) + (size_t)k];
		}
	return v;
}

/*
 * Whether a lobe (relight_lobe.h, capture frame) lies inside the cells as they
 * stand for this render: its centre and four points 2 sigma (at least one
 * texel) out are in some light's cell; else its light is partly the
 * monitors' (the matte term) or unsampled, and eq. 6 stays.
 */
static bool lobe_in_cells(const struct relight_job *c, const struct mat3 *to_lab, const float *lobe)
{
	if (!c->cell || c->w != c->map_w || c->h != c->map_h)
		return false;
	struct vec3 u = m3_apply(to_lab, v3(lobe[1], lobe[2], lobe[3]));
	struct vec3 a = fabs(u.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0);
	struct vec3 e1 = v3_norm(v3_cross(a, u)), e2 = v3_cross(u, e1);
	double r = fmax(2 * lobe[4], VT_PI / (double)c->h);
	for (int p = 0; p < 5; p++) {
		double ang = p * VT_PI / 2, rr = p ? r : 0;
		struct vec3 d = v3_norm(v3_add(v3_scale(u, cos(rr)),
					       v3_scale(v3_add(v3_scale(e1, cos(ang)), v3_scale(e2, sin(ang))), sin(rr))));
		double pol = acos(fmax(-1, fmin(1, d.z))), az = atan2(d.y, d.x);
		long x = (long)floor((az + VT_PI) / (2 * VT_PI) * (double)c->w), y = (long)floor(pol / VT_PI * (double)c->h);
		x = ((x % (long)c->w) + (long)c->w) % (long)c->w;
		y = y < 0 ? 0 : y >= (long)c->h ? (long)c->h - 1 : y;
		if (c->cell[(size_t)y * c->w + (size_t)x] < 0)
			return false;
	}
	return true;
}

void relight_job_free(struct relight_job *j)
{
	free(j->wt);
	free(j->cell);
	memset(j, 0, sizeof(*j));
}

int relight_view_begin(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		       const struct env_map *env, double render_tt_deg, unsigned flags,
		       struct relight_cells *c, const struct vt_image *smooth, struct relight_job *j,
		       struct vt_err *err)
{
	int rc;

	memset(j, 0, sizeof(*j));
	if (!pca->n_images)
		return vt_errf(err, -VT_EMISSING, "relight: the PCA model holds no image");
	if (smooth && (smooth->width != pca->width || smooth->height != pca->height ||
		       smooth->channels != RELIGHT_SMOOTH_CHANNELS))
		return vt_errf(err, -VT_ERANGE, "relight: the smoothness image is %zux%zux%zu, the light images "
			       "%ux%u (x %d)", smooth->width, smooth->height, smooth->channels, pca->width,
			       pca->height, RELIGHT_SMOOTH_CHANNELS);
	j->wt = calloc(3 * (size_t)pca->n_images + 3 * LT_W * LT_H, sizeof(double));
	if (!j->wt)
		return -ENOMEM;
	j->pca = pca;
	j->env = env;
	j->smooth = smooth;
	j->to_lab = m3_rot_z((render_tt_deg - view_tt_deg) * DEG);
	double *g = j->wt + 3 * (size_t)pca->n_images;
	rc = relight_weights_cached(rig, pca, view_tt_deg, env, render_tt_deg, flags, c, j->wt, err);
	if (!rc && smooth)
		rc = relight_map_tables(env, c, 1);
	if (!rc && smooth) {
		memcpy(g, c->none_g, 3 * LT_W * LT_H * sizeof(double));
		const struct vt_image *cl = cell_map(env, c);
		j->map_w = cl->width;
		j->map_h = cl->height;
		j->w = c->w;
		j->h = c->h;
		if (c->cell) {
			j->cell = malloc(c->w * c->h * sizeof(int32_t));
			if (!j->cell)
				rc = -ENOMEM;
			else
				memcpy(j->cell, c->cell, c->w * c->h * sizeof(int32_t));
		}
	}
	if (rc)
		relight_job_free(j);
	return rc;
}

int relight_view_finish(struct relight_job *j, struct vt_image *out, struct vt_err *err)
{
	const struct pca_model *pca = j->pca;
	const struct vt_image *smooth = j->smooth;
	const double *w = j->wt, *g = j->wt + 3 * (size_t)pca->n_images;
	int rc = pca_relight(pca, w, out, err);
	if (!rc && smooth) {
		for (size_t i = 0; i < out->width * out->height; i++) {
			const float *sp = smooth->data + RELIGHT_SMOOTH_CHANNELS * i;
			const float *lobe = sp + RELIGHT_LOBE_CHANNEL;
			double lob[3];
			bool use_lobe = lobe[0] > 0 && lobe_in_cells(j, &j->to_lab, lobe);
			long sj = (long)sp[RELIGHT_SPIKE_CHANNEL] - 1;
			if (use_lobe)
				rlobe_eval(lobe, j->env, &j->to_lab, lob);
			for (int k = 0; k < 3 && use_lobe; k++) {
				float *o = &out->data[3 * i + (size_t)k];
				if (sj >= 0 && (size_t)sj < pca->n_images) /* a highlight over eq. 6's base */
					*o = (float)fmax(0, *o - w[3 * (size_t)sj + (size_t)k] *
								 sp[RELIGHT_SPIKE_CHANNEL + 1 + k]) + (float)lob[k];
				else
					*o = (float)((1 - lobe[0]) * *o + lobe[0] * lob[k]);
			}
			if (!(sp[0] > 0))
				continue;
			for (int k = 0; k < 3; k++) {
				struct vec3 b = v3(sp[1 + 3 * k], sp[2 + 3 * k], sp[3 + 3 * k]);
				double len = v3_len(b);
				double lam = len > 0 ? len * none_lookup(g, m3_apply(&j->to_lab, v3_scale(b, 1 / len)), k) : 0;
				float *o = &out->data[3 * i + (size_t)k];
				*o = (float)((1 - sp[0]) * *o + sp[0] * lam);
			}
		}
	}
	if (rc)
		img_free(out);
	relight_job_free(j);
	return rc;
}

int relight_view(const struct rig *rig, const struct pca_model *pca, double view_tt_deg,
		 const struct env_map *env, double render_tt_deg, unsigned flags,
		 struct relight_cells *cache, const struct vt_image *smooth, struct vt_image *out,
		 struct vt_err *err)
{
	struct relight_cells local = { 0 };
	struct relight_job j;
	memset(out, 0, sizeof(*out));
	int rc = relight_view_begin(rig, pca, view_tt_deg, env, render_tt_deg, flags, cache ? cache : &local, smooth,
				    &j, err);
	if (!rc)
		rc = relight_view_finish(&j, out, err);
	relight_cells_free(&local);
	return rc;
}

/*
 * Solve the 3 x 3 symmetric system a x = r (a = sum of l l^T over unit l);
 * false when the directions do not span space well: det(a) / (tr(a) / 3)^3
 * (1 for directions spread alike in every direction) below 1e-3, e.g. lamps
 * in one plane (one arc rotation), where the normal across it is unknown.
 */
static bool solve3(const double a[9], const double r[3], double x[3])
{
	double c0 = a[4] * a[8] - a[5] * a[7], c1 = a[5] * a[6] - a[3] * a[8], c2 = a[3] * a[7] - a[4] * a[6];
	double det = a[0] * c0 + a[1] * c1 + a[2] * c2;
	double t = (a[0] + a[4] + a[8]) / 3;
	if (!(t > 0) || !(det > 1e-3 * t * t * t))
		return false;
	double inv[9] = { c0, a[2] * a[7] - a[1] * a[8], a[1] * a[5] - a[2] * a[4],
			  c1, a[0] * a[8] - a[2] * a[6], a[2] * a[3] - a[0] * a[5],
			  c2, a[1] * a[6] - a[0] * a[7], a[0] * a[4] - a[1] * a[3] };
	for (int i = 0; i < 3; i++)
		x[i] = (inv[3 * i] * r[0] + inv[3 * i + 1] * r[1] + inv[3 * i + 2] * r[2]) / det;
	return true;
}

int relight_smoothness(const struct rig *rig, const struct pca_model *pca, struct vt_image *out,
		       struct vt_err *err)
{
	size_t n = pca->n_images, np = (size_t)pca->width * pca->height;
	float *l = malloc(n * np * 3 * sizeof(float)); /* per image, pixel, channel: per unit power */
	double *var = malloc(3 * n * sizeof(double));  /* per image, channel: the noise variance of l */
	double *pwr = malloc(3 * n * sizeof(double));  /* per image, channel: the lamp's power */
	struct vec3 *dir = malloc(n * sizeof(*dir));
	int rc = 0;

	memset(out, 0, sizeof(*out));
	if (!l || !dir || !var || !pwr) {
		free(l);
		free(var);
		free(pwr);
		free(dir);
		return -ENOMEM;
	}
	if (!n)
		rc = vt_errf(err, -VT_EMISSING, "relight: the PCA model holds no image");
	struct vec3 centre = v3(0, 0, rig->light_arc_z0_mm);
	for (size_t j = 0; !rc && j < n; j++) {
		struct vt_image r = { 0 };
		if (pca->light[j] < 0 || (size_t)pca->light[j] >= rig->n_lights) {
			rc = vt_errf(err, -VT_ERANGE, "relight: image %zu: light %d is not in the rig", j,
				     pca->light[j]);
			break;
		}
		const struct rig_light *lt = &rig->light[pca->light[j]];
		double sr = lt->distance_mm > 0 ? fmin(1, lt->radius_mm / lt->distance_mm) : 0;
		double om = 2 * VT_PI * (1 - sqrt(1 - sr * sr));
		dir[j] = v3_norm(v3_sub(rig_light_position(rig, (size_t)pca->light[j], pca->rotation_deg[j]), centre));
		if ((rc = pca_reconstruct(pca, j, &r, err)))
			break;
		for (int k = 0; k < 3; k++) {
			double pw = lt->radiance[k] * om, sd = pw > 0 ? pca->rms_bound / pw : 0;
			var[3 * j + (size_t)k] = isfinite(sd) ? sd * sd : 0;
			pwr[3 * j + (size_t)k] = pw;
		}
		for (size_t i = 0; i < np; i++)
			for (int k = 0; k < 3; k++) {
				double pw = lt->radiance[k] * om;
				l[(j * np + i) * 3 + (size_t)k] = pw > 0 ? (float)fmax(0, r.data[3 * i + (size_t)k] / pw) : 0;
			}
		img_free(&r);
	}
	/* the ramp: from two lights alike (a highlight between two lamps) to a Lambertian pixel
	 * facing the horizon where the arc sampled least (the least ratio over 72 azimuths) */
	double lo = 2.0 / (double)n, hi = 1;
	for (int a = 0; !rc && a < 72; a++) {
		struct vec3 nrm = v3(cos(a * 5 * DEG), sin(a * 5 * DEG), 0);
		double c1 = 0, c2 = 0;
		for (size_t j = 0; j < n; j++) {
			double c = fmax(0, v3_dot(nrm, dir[j]));
			c1 += c;
			c2 += c * c;
		}
		if (c2 > 0)
			hi = fmin(hi, c1 * c1 / ((double)n * c2));
	}
	hi = fmax(hi, lo + 0.05);
	if (!rc)
		rc = img_alloc(out, pca->width, pca->height, RELIGHT_SMOOTH_CHANNELS, err);
	/* the lobes' inputs: the cells' radius, the lamps' angular radius, the noise per lamp
	 * (the PCA's achieved error where it is above its bound) */
	double *nn = malloc(n * sizeof(double)), *sdl = malloc(n * sizeof(double)), r_lamp = 0;
	float *lp = malloc(3 * n * sizeof(float));
	if (!rc && (!nn || !sdl || !lp))
		rc = -ENOMEM;
	double cap = rc ? 0 : cell_cap(dir, n, nn);
	for (size_t j = 0; !rc && j < n; j++) {
		const struct rig_light *lt = &rig->light[pca->light[j]];
		double sr = lt->distance_mm > 0 ? fmin(1, lt->radius_mm / lt->distance_mm) : 0;
		double pw = lt->radiance[1] * 2 * VT_PI * (1 - sqrt(1 - sr * sr));
		double e = fmax(pca->rms_bound, pca->rms_error);
		sdl[j] = pw > 0 && isfinite(e / pw) ? e / pw : INFINITY;
		r_lamp += asin(sr) / (double)n;
	}
	for (size_t i = 0; !rc && i < np; i++) {
		float *o = out->data + RELIGHT_SMOOTH_CHANNELS * i;
		for (size_t j = 0; j < n; j++)
			memcpy(lp + 3 * j, l + (j * np + i) * 3, 3 * sizeof(float));
		bool silent = true;
		for (size_t j = 0; j < n && silent; j++)
			silent = 0.2126 * lp[3 * j] + 0.7152 * lp[3 * j + 1] + 0.0722 * lp[3 * j + 2] < 3 * sdl[j];
		o[RELIGHT_SILENT_CHANNEL] = silent ? 1.0f : 0.0f;
		rlobe_fit(n, dir, lp, sdl, r_lamp, cap, o + RELIGHT_LOBE_CHANNEL);
		if (!(o[RELIGHT_LOBE_CHANNEL] > 0)) {
			double sr[3];
			long sj = rlobe_spike(n, dir, lp, sdl, r_lamp, cap, o + RELIGHT_LOBE_CHANNEL, sr);
			o[RELIGHT_SPIKE_CHANNEL] = (float)(sj + 1);
			for (int k = 0; sj >= 0 && k < 3; k++)
				o[RELIGHT_SPIKE_CHANNEL + 1 + k] = (float)(sr[k] * pwr[3 * (size_t)sj + (size_t)k]);
		}
		double s1 = 0, s2 = 0;
		for (size_t j = 0; j < n; j++) {
			const float *p = l + (j * np + i) * 3;
			double y = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
			s1 += y;
			s2 += y * y;
		}
		double pr = s2 > 0 ? s1 * s1 / ((double)n * s2) : 0;
		o[0] = (float)fmin(1, fmax(0, (pr - lo) / (hi - lo)));
		if (!(o[0] > 0))
			continue;
		/* b_c = (rho_c / pi) n: least squares on the lights it faces (b . l_j > 0),
		 * starting from all of them; a few rounds settle the set */
		double res = 0, tot = 0, noise = 0;
		bool all = true;
		for (int k = 0; k < 3; k++) {
			double b[3] = { 0, 0, 0 };
			bool have = false;
			for (int round = 0; round < 4; round++) {
				double a[9] = { 0 }, r[3] = { 0 }, x[3];
				size_t used = 0;
				for (size_t j = 0; j < n; j++) {
					struct vec3 d = dir[j];
					if (have && b[0] * d.x + b[1] * d.y + b[2] * d.z <= 0)
						continue;
					double dv[3] = { d.x, d.y, d.z }, y = l[(j * np + i) * 3 + (size_t)k];
					for (int u = 0; u < 3; u++) {
						r[u] += dv[u] * y;
						for (int v = 0; v < 3; v++)
							a[3 * u + v] += dv[u] * dv[v];
					}
					used++;
				}
				if (used < 4 || !solve3(a, r, x))
					break;
				memcpy(b, x, sizeof(b));
				have = true;
			}
			for (int u = 0; u < 3; u++)
				o[1 + 3 * k + u] = have ? (float)b[u] : 0;
			all = all && have;
			/* the variation over the lights the clamped cosine leaves, and all of it
			 * about the channel's mean (the response of a pixel lit alike by every
			 * light, which no cosine makes) */
			double mean = 0;
			for (size_t j = 0; have && j < n; j++)
				mean += l[(j * np + i) * 3 + (size_t)k];
			mean /= (double)n;
			for (size_t j = 0; have && j < n; j++) {
				double y = l[(j * np + i) * 3 + (size_t)k];
				double f = fmax(0, b[0] * dir[j].x + b[1] * dir[j].y + b[2] * dir[j].z);
				res += (y - f) * (y - f);
				tot += (y - mean) * (y - mean);
				noise += var[3 * j + (size_t)k];
			}
		}
		/* R^2 of the cosine against the constant, both sums less what the noise
		 * puts in them (n - 3 and n - 1 degrees of freedom) */
		double dn = (double)n, vt = tot - noise * (dn - 1) / dn, vr = fmax(0, res - noise * (dn - 3) / dn);
		o[0] *= all && vt > 0 ? (float)fmin(1, fmax(0, 1 - vr / vt)) : 0;
	}
	free(l);
	free(var);
	free(pwr);
	free(dir);
	free(nn);
	free(sdl);
	free(lp);
	return rc;
}
