#include "render/hull.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "lib/log.h"
#include "lib/parallel.h"

#define DEG (VT_PI / 180.0)
#define COARSE 64
#define MAX_IVL 16      /* intervals kept per LDI ray */
#define KEEP_DOT 0.55   /* |n . axis| for a point to be kept from that axis */

void hull_opts_default(struct hull_opts *o)
{
	o->resolution = 128;
	o->threshold = 0.5;
	o->threads = 0;
}

void hull_camera_to_object(const struct rig_camera *lab, double tt_deg, struct rig_camera *obj)
{
	struct mat3 to_obj = m3_rot_z(-tt_deg * DEG), to_lab = m3_rot_z(tt_deg * DEG);

	*obj = *lab;
	obj->center = m3_apply(&to_obj, lab->center);
	obj->R = m3_mul(&lab->R, &to_lab);
}

void hull_free(struct hull *h)
{
	if (!h)
		return;
	free(h->pt);
	free(h->view);
	free(h->vis);
	free(h->occ);
	memset(h, 0, sizeof(*h));
}

/* A view as the LDI sees it: its camera and its cleaned silhouette mask (0/1). */
struct sview {
	const struct rig_camera *cam;
	const uint8_t *m;
	size_t w, h;
};

/* Bilinear silhouette value at continuous pixel coordinates; 0 outside the image. */
static double sil_at(const struct sview *v, double px, double py)
{
	double x = px - 0.5, y = py - 0.5;
	if (!(px >= 0 && py >= 0 && px <= (double)v->w && py <= (double)v->h))
		return 0;
	long x0 = (long)floor(x), y0 = (long)floor(y);
	double fx = x - (double)x0, fy = y - (double)y0, acc = 0;
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			long xi = x0 + i, yj = y0 + j;
			xi = xi < 0 ? 0 : xi >= (long)v->w ? (long)v->w - 1 : xi;
			yj = yj < 0 ? 0 : yj >= (long)v->h ? (long)v->h - 1 : yj;
			if (v->m[(size_t)yj * v->w + (size_t)xi])
				acc += (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
		}
	return acc;
}

static bool inside_view(const struct sview *v, double thr, struct vec3 p)
{
	double px, py;
	if (!rig_camera_project(v->cam, p, &px, &py))
		return false;
	return sil_at(v, px, py) > thr;
}

struct ivl {
	float a, b;
};

/* Append to out the parts of [ta, tb] of ray o + t d that lie in view v's silhouette cone. */
static size_t view_intervals(const struct sview *v, double thr, struct vec3 o, struct vec3 d,
			     double ta, double tb, struct ivl *out, size_t n_out, size_t cap)
{
	double x0, y0, x1, y1;
	size_t n = 512;
	if (rig_camera_project(v->cam, v3_madd(o, d, ta), &x0, &y0) &&
	    rig_camera_project(v->cam, v3_madd(o, d, tb), &x1, &y1)) {
		double len = hypot(x1 - x0, y1 - y0);
		n = (size_t)fmin(8192, ceil(2 * len) + 2);
	}
	double dt = (tb - ta) / (double)n, start = ta;
	bool prev = inside_view(v, thr, v3_madd(o, d, ta));
	for (size_t i = 1; i <= n; i++) {
		double t = i == n ? tb : ta + (double)i * dt;
		bool cur = inside_view(v, thr, v3_madd(o, d, t));
		if (cur == prev)
			continue;
		double lo = t - dt, hi = t;
		for (int it = 0; it < 14; it++) {
			double mid = 0.5 * (lo + hi);
			if (inside_view(v, thr, v3_madd(o, d, mid)) == prev)
				lo = mid;
			else
				hi = mid;
		}
		double tc = 0.5 * (lo + hi);
		if (cur) {
			start = tc;
		} else if (n_out < cap) {
			out[n_out++] = (struct ivl){ (float)start, (float)tc };
		} else {
			out[cap - 1].b = (float)tc; /* overflow: merge into the last */
		}
		prev = cur;
	}
	if (prev) {
		if (n_out < cap)
			out[n_out++] = (struct ivl){ (float)start, (float)tb };
		else
			out[cap - 1].b = (float)tb;
	}
	return n_out;
}

struct build {
	const struct hull_view *views;
	size_t n_views;
	const bool *use;
	const struct sview *sv;
	double thr;
	double bmin[3], h;
	uint32_t dim[3];
	struct ivl *ivl[3];     /* per axis: rays x MAX_IVL */
	uint8_t *cnt[3];        /* per axis: rays */
	int axis;
	float *occ;             /* raw occupancy, dim product */
	float *occs;            /* smoothed */
	struct hull *hull;
};

static void ray_setup(const struct build *b, int axis, size_t r, struct vec3 *o, struct vec3 *d)
{
	int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
	double p[3], e[3] = { 0, 0, 0 };
	size_t i = r % b->dim[a1], j = r / b->dim[a1];
	p[axis] = b->bmin[axis];
	p[a1] = b->bmin[a1] + ((double)i + 0.5) * b->h;
	p[a2] = b->bmin[a2] + ((double)j + 0.5) * b->h;
	e[axis] = 1;
	*o = v3(p[0], p[1], p[2]);
	*d = v3(e[0], e[1], e[2]);
}

static void ldi_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct build *b = ctx;
	int axis = b->axis;
	double len = (double)b->dim[axis] * b->h;
	struct ivl cur[MAX_IVL], nxt[MAX_IVL];

	for (size_t r = begin; r < end; r++) {
		struct vec3 o, d;
		size_t nc = 1;
		ray_setup(b, axis, r, &o, &d);
		cur[0] = (struct ivl){ 0, (float)len };
		for (size_t v = 0; v < b->n_views && nc; v++) {
			if (!b->use[v])
				continue;
			size_t nn = 0;
			for (size_t k = 0; k < nc; k++)
				nn = view_intervals(&b->sv[v], b->thr, o, d, cur[k].a, cur[k].b, nxt,
						    nn, MAX_IVL);
			nc = 0;
			for (size_t k = 0; k < nn; k++)
				if (nxt[k].b - nxt[k].a > 1e-4f)
					cur[nc++] = nxt[k];
		}
		memcpy(b->ivl[axis] + r * MAX_IVL, cur, nc * sizeof(cur[0]));
		b->cnt[axis][r] = (uint8_t)nc;
	}
}

static size_t vox(const uint32_t *dim, size_t x, size_t y, size_t z)
{
	return (z * dim[1] + y) * dim[0] + x;
}

/* Trilinear sample of a grid (values at voxel centres), 0 outside. */
static double grid_at(const float *g, const uint8_t *g8, const uint32_t *dim, const double *bmin,
		      double h, const double p[3])
{
	double f[3];
	long i0[3];
	for (int k = 0; k < 3; k++) {
		double x = (p[k] - bmin[k]) / h - 0.5;
		if (!(x > -1 && x < (double)dim[k]))
			return 0;
		i0[k] = (long)floor(x);
		f[k] = x - (double)i0[k];
	}
	double acc = 0;
	for (int c = 0; c < 8; c++) {
		long ix = i0[0] + (c & 1), iy = i0[1] + ((c >> 1) & 1), iz = i0[2] + ((c >> 2) & 1);
		if (ix < 0 || iy < 0 || iz < 0 || ix >= (long)dim[0] || iy >= (long)dim[1] ||
		    iz >= (long)dim[2])
			continue;
		double w = ((c & 1) ? f[0] : 1 - f[0]) * (((c >> 1) & 1) ? f[1] : 1 - f[1]) *
			   (((c >> 2) & 1) ? f[2] : 1 - f[2]);
		size_t idx = vox(dim, (size_t)ix, (size_t)iy, (size_t)iz);
		acc += w * (g ? g[idx] : g8[idx] / 255.0);
	}
	return acc;
}

double hull_occupancy(const struct hull *h, const double p[3])
{
	if (!h || !h->occ)
		return 0;
	return grid_at(NULL, h->occ, h->dim, h->bmin, h->spacing, p);
}

/* Occupancy grid: mean over the axes of the inside fraction of each voxel's LDI ray. */
static void build_occupancy(struct build *b)
{
	const uint32_t *dim = b->dim;
	for (int axis = 0; axis < 3; axis++) {
		int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
		size_t n_rays = (size_t)dim[a1] * dim[a2];
		for (size_t r = 0; r < n_rays; r++) {
			size_t c[3];
			c[a1] = r % dim[a1];
			c[a2] = r / dim[a1];
			for (size_t k = 0; k < b->cnt[axis][r]; k++) {
				const struct ivl *iv = &b->ivl[axis][r * MAX_IVL + k];
				double ta = iv->a / b->h, tb = iv->b / b->h;
				long k0 = (long)floor(ta), k1 = (long)floor(tb);
				for (long q = k0; q <= k1; q++) {
					if (q < 0 || q >= (long)dim[axis])
						continue;
					double ov = fmin(tb, (double)q + 1) - fmax(ta, (double)q);
					if (ov <= 0)
						continue;
					c[axis] = (size_t)q;
					b->occ[vox(dim, c[0], c[1], c[2])] += (float)(ov / 3.0);
				}
			}
		}
	}
	/* separable [1 2 1] / 4 smoothing for the normals */
	size_t n = (size_t)dim[0] * dim[1] * dim[2];
	float *tmp = b->occs;
	memcpy(tmp, b->occ, n * sizeof(float));
	float *line = malloc(sizeof(float) * (dim[0] > dim[1] ? (dim[0] > dim[2] ? dim[0] : dim[2])
							      : (dim[1] > dim[2] ? dim[1] : dim[2])));
	if (!line)
		return; /* unsmoothed normals are still usable */
	for (int axis = 0; axis < 3; axis++) {
		size_t stride = axis == 0 ? 1 : axis == 1 ? dim[0] : (size_t)dim[0] * dim[1];
		for (size_t s = 0; s < n; s++) {
			size_t c[3] = { s % dim[0], (s / dim[0]) % dim[1], s / ((size_t)dim[0] * dim[1]) };
			if (c[axis] != 0)
				continue;
			size_t L = dim[axis];
			for (size_t q = 0; q < L; q++)
				line[q] = tmp[s + q * stride];
			for (size_t q = 0; q < L; q++) {
				float l = q ? line[q - 1] : 0, r = q + 1 < L ? line[q + 1] : 0;
				tmp[s + q * stride] = 0.25f * l + 0.5f * line[q] + 0.25f * r;
			}
		}
	}
	free(line);
}

static struct vec3 occ_normal(const struct build *b, struct vec3 p, bool *ok)
{
	double g[3];
	for (int k = 0; k < 3; k++) {
		double a[3] = { p.x, p.y, p.z }, c[3] = { p.x, p.y, p.z };
		a[k] += b->h;
		c[k] -= b->h;
		g[k] = grid_at(b->occs, NULL, b->dim, b->bmin, b->h, a) -
		       grid_at(b->occs, NULL, b->dim, b->bmin, b->h, c);
	}
	struct vec3 n = v3(-g[0], -g[1], -g[2]);
	double l = v3_len(n);
	*ok = l > 1e-4;
	return *ok ? v3_scale(n, 1 / l) : n;
}

static void vis_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct build *b = ctx;
	struct hull *h = b->hull;
	double exit_pad = 1.5 * b->h;

	for (size_t i = begin; i < end; i++) {
		const struct hull_point *pt = &h->pt[i];
		struct vec3 p = v3(pt->p[0], pt->p[1], pt->p[2]), n = v3(pt->n[0], pt->n[1], pt->n[2]);
		uint64_t *bits = h->vis + i * h->vis_words;
		for (size_t v = 0; v < b->n_views; v++) {
			const struct hull_view *hv = &b->views[v];
			double px, py;
			if (!rig_camera_project(&hv->cam, p, &px, &py) || px < 0 || py < 0 ||
			    px >= (double)hv->cam.width || py >= (double)hv->cam.height)
				continue;
			struct vec3 d = v3_norm(v3_sub(hv->cam.center, p));
			if (v3_dot(d, n) < -0.1)
				continue;
			/* box exit distance along d */
			double tmax = 1e30;
			double pp[3] = { p.x, p.y, p.z }, dd[3] = { d.x, d.y, d.z };
			for (int k = 0; k < 3; k++) {
				double hi = b->bmin[k] + b->dim[k] * b->h;
				if (dd[k] > 1e-12)
					tmax = fmin(tmax, (hi - pp[k]) / dd[k]);
				else if (dd[k] < -1e-12)
					tmax = fmin(tmax, (b->bmin[k] - pp[k]) / dd[k]);
			}
			bool occluded = false;
			for (double s = exit_pad; s < tmax; s += 0.75 * b->h) {
				double q[3] = { pp[0] + s * dd[0], pp[1] + s * dd[1], pp[2] + s * dd[2] };
				if (grid_at(b->occ, NULL, b->dim, b->bmin, b->h, q) > 0.5) {
					occluded = true;
					break;
				}
			}
			if (!occluded)
				bits[v / 64] |= (uint64_t)1 << (v % 64);
		}
	}
}

/*
 * The silhouette cleaned for the hull: 8-connected components smaller than
 * 5 % of the largest (and than 4 pixels) are dropped as the matte's false
 * positives, which would otherwise blow up the search box and fragment every
 * LDI interval (they cannot survive the intersection over all views anyway).
 * mask (W x H, allocated by the caller) receives 0/1; r the bounding
 * rectangle of what is kept, padded by 2 px.
 */
static bool keep(size_t area, size_t big)
{
	return area == big || (area >= 4 && (double)area >= 0.05 * (double)big);
}

static int sil_clean(const struct vt_image *s, size_t ch, double thr, uint8_t *mask, double r[4])
{
	size_t W = s->width, H = s->height, n = W * H, n_comp = 0;
	int32_t *lab = malloc(n * sizeof(int32_t));
	size_t *stack = malloc(n * sizeof(size_t));
	size_t *area = NULL;
	double (*box)[4] = NULL;
	if (!lab || !stack) {
		free(lab);
		free(stack);
		return -ENOMEM;
	}
	for (size_t i = 0; i < n; i++)
		lab[i] = s->data[i * s->channels + ch] > thr ? 0 : -1;
	for (size_t i = 0; i < n; i++) {
		if (lab[i] != 0)
			continue;
		if (n_comp % 64 == 0) {
			size_t *na = realloc(area, (n_comp + 64) * sizeof(size_t));
			double (*nb)[4] = realloc(box, (n_comp + 64) * sizeof(*box));
			if (na)
				area = na;
			if (nb)
				box = nb;
			if (!na || !nb) {
				free(lab);
				free(stack);
				free(area);
				free(box);
				return -ENOMEM;
			}
		}
		size_t top = 0, c = n_comp++;
		area[c] = 0;
		box[c][0] = box[c][1] = 1e30;
		box[c][2] = box[c][3] = -1e30;
		lab[i] = (int32_t)(c + 1);
		stack[top++] = i;
		while (top) {
			size_t q = stack[--top], x = q % W, y = q / W;
			area[c]++;
			box[c][0] = fmin(box[c][0], (double)x);
			box[c][1] = fmin(box[c][1], (double)y);
			box[c][2] = fmax(box[c][2], (double)x + 1);
			box[c][3] = fmax(box[c][3], (double)y + 1);
			for (int dy = -1; dy <= 1; dy++)
				for (int dx = -1; dx <= 1; dx++) {
					long xx = (long)x + dx, yy = (long)y + dy;
					if (xx < 0 || yy < 0 || xx >= (long)W || yy >= (long)H)
						continue;
					size_t k = (size_t)yy * W + (size_t)xx;
					if (lab[k] == 0) {
						lab[k] = (int32_t)(c + 1);
						stack[top++] = k;
					}
				}
		}
	}
	size_t big = 0;
	for (size_t c = 0; c < n_comp; c++)
		big = area[c] > big ? area[c] : big;
	r[0] = r[1] = 1e30;
	r[2] = r[3] = -1e30;
	for (size_t i = 0; i < n; i++)
		mask[i] = lab[i] > 0 && keep(area[lab[i] - 1], big);
	for (size_t c = 0; c < n_comp; c++) {
		if (!keep(area[c], big))
			continue;
		r[0] = fmin(r[0], box[c][0] - 2);
		r[1] = fmin(r[1], box[c][1] - 2);
		r[2] = fmax(r[2], box[c][2] + 2);
		r[3] = fmax(r[3], box[c][3] + 2);
	}
	free(lab);
	free(stack);
	free(area);
	free(box);
	return 0;
}

/* The conservative box: coarse cells overlapping every silhouette's bounding rectangle. */
static int coarse_box(const struct hull_view *views, size_t n, const bool *use,
		      double (*rect)[4], double *bmin, double *bmax, struct vt_err *err)
{
	struct vec3 c0 = v3(0, 0, 0);
	double dist = 0;
	size_t nu = 0;

	for (size_t v = 0; v < n; v++) {
		if (!use[v])
			continue;
		c0 = v3_add(c0, views[v].cam.center);
		nu++;
	}
	/* the point nearest all optical axes (least squares), as the search centre */
	double A[3][3] = { { 0 } }, bb[3] = { 0 };
	for (size_t v = 0; v < n; v++) {
		if (!use[v])
			continue;
		struct vec3 o, d;
		rig_camera_ray(&views[v].cam, views[v].cam.cx, views[v].cam.cy, &o, &d);
		double dv[3] = { d.x, d.y, d.z }, ov[3] = { o.x, o.y, o.z };
		for (int i = 0; i < 3; i++) {
			for (int j = 0; j < 3; j++) {
				double m = (i == j) - dv[i] * dv[j];
				A[i][j] += m;
				bb[i] += m * ov[j];
			}
		}
	}
	double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
		     A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
		     A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
	struct vec3 c;
	if (fabs(det) > 1e-9) {
		double x[3];
		for (int k = 0; k < 3; k++) {
			double M[3][3];
			memcpy(M, A, sizeof(M));
			for (int i = 0; i < 3; i++)
				M[i][k] = bb[i];
			x[k] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) -
				M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
				M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) /
			       det;
		}
		c = v3(x[0], x[1], x[2]);
	} else {
		c = v3(0, 0, 0);
	}
	for (size_t v = 0; v < n; v++)
		if (use[v])
			dist += v3_len(v3_sub(views[v].cam.center, c)) / (double)nu;
	double half = 0.7 * dist, cell = 2 * half / COARSE;
	for (int k = 0; k < 3; k++) {
		bmin[k] = 1e30;
		bmax[k] = -1e30;
	}
	double cc[3] = { c.x, c.y, c.z };
	bool any = false;
	for (size_t iz = 0; iz < COARSE; iz++)
		for (size_t iy = 0; iy < COARSE; iy++)
			for (size_t ix = 0; ix < COARSE; ix++) {
				double q[3] = { cc[0] - half + ((double)ix + 0.5) * cell,
						cc[1] - half + ((double)iy + 0.5) * cell,
						cc[2] - half + ((double)iz + 0.5) * cell };
				struct vec3 p = v3(q[0], q[1], q[2]);
				bool in = true;
				for (size_t v = 0; v < n && in; v++) {
					if (!use[v])
						continue;
					double px, py;
					const struct rig_camera *cam = &views[v].cam;
					struct vec3 pc = m3_apply(&cam->R, v3_sub(p, cam->center));
					if (pc.z <= cell || !rig_camera_project(cam, p, &px, &py)) {
						in = false;
						break;
					}
					double rad = 1.2 * cam->fx * cell / pc.z + 1;
					in = px + rad >= rect[v][0] && px - rad <= rect[v][2] &&
					     py + rad >= rect[v][1] && py - rad <= rect[v][3];
				}
				if (!in)
					continue;
				any = true;
				for (int k = 0; k < 3; k++) {
					bmin[k] = fmin(bmin[k], q[k] - cell);
					bmax[k] = fmax(bmax[k], q[k] + cell);
				}
			}
	if (!any)
		return vt_errf(err, -VT_ERANGE,
			       "hull: no region is inside every silhouette (inconsistent silhouettes or poses)");
	return 0;
}

/*
 * Which views have a silhouette pixel (S > threshold) into use[] and *n_use;
 * a view with none is logged and ignored. A silhouette missing or not of
 * its camera's size is -VT_ERANGE.
 */
static int usable_views(const struct hull_view *views, size_t n, double threshold, bool *use,
			size_t *n_use, struct vt_err *err)
{
	for (size_t v = 0; v < n; v++) {
		const struct vt_image *s = views[v].sil;
		if (!s || !s->data || s->width != views[v].cam.width ||
		    s->height != views[v].cam.height || views[v].sil_channel >= s->channels)
			return vt_errf(err, -VT_ERANGE,
				       "hull: viewpoint p%d c%d: silhouette missing or not the camera's size",
				       views[v].pos, views[v].camera);
		size_t cnt = 0;
		for (size_t i = 0; i < s->width * s->height; i++)
			cnt += s->data[i * s->channels + views[v].sil_channel] > threshold;
		use[v] = cnt > 0;
		if (!use[v])
			vt_log(VT_LOG_WARN, "hull", "viewpoint p%d c%d: empty silhouette, ignored",
			       views[v].pos, views[v].camera);
		*n_use += use[v];
	}
	return 0;
}

/* Each used view's cleaned silhouette mask (owned by sv[v].m) and its bounding rectangle. */
static int clean_silhouettes(const struct hull_view *views, size_t n, const bool *use,
			     double threshold, struct sview *sv, double (*rect)[4])
{
	for (size_t v = 0; v < n; v++) {
		const struct vt_image *s = views[v].sil;
		sv[v].cam = &views[v].cam;
		sv[v].w = s->width;
		sv[v].h = s->height;
		if (!use[v])
			continue;
		uint8_t *m = malloc(s->width * s->height);
		if (!m || sil_clean(s, views[v].sil_channel, threshold, m, rect[v])) {
			free(m);
			return -ENOMEM;
		}
		sv[v].m = m;
	}
	return 0;
}

/*
 * The surface points from the intervals' endpoints along the three axes
 * (h->pt has room for all of them): the occupancy's normal, or the ray's
 * where that points the wrong way; points seen too obliquely from their
 * axis are left to the other axes.
 */
static void endpoint_points(const struct build *b, struct hull *h)
{
	for (int a = 0; a < 3; a++) {
		size_t rays = (size_t)b->dim[(a + 1) % 3] * b->dim[(a + 2) % 3];
		for (size_t r = 0; r < rays; r++) {
			struct vec3 ro, rd;
			ray_setup(b, a, r, &ro, &rd);
			for (size_t k = 0; k < b->cnt[a][r]; k++) {
				const struct ivl *iv = &b->ivl[a][r * MAX_IVL + k];
				for (int end = 0; end < 2; end++) {
					double t = end ? iv->b : iv->a, sgn = end ? 1 : -1;
					struct vec3 p = v3_madd(ro, rd, t);
					bool ok;
					struct vec3 nn = occ_normal(b, p, &ok);
					double na[3] = { nn.x, nn.y, nn.z };
					if (!ok || na[a] * sgn <= 0) {
						nn = v3_scale(rd, sgn);
						na[0] = nn.x, na[1] = nn.y, na[2] = nn.z;
					}
					if (fabs(na[a]) < KEEP_DOT)
						continue;
					struct hull_point *pt = &h->pt[h->n_points++];
					pt->p[0] = (float)p.x, pt->p[1] = (float)p.y, pt->p[2] = (float)p.z;
					pt->n[0] = (float)nn.x, pt->n[1] = (float)nn.y, pt->n[2] = (float)nn.z;
					/* cover the LDI cell lifted onto the tangent plane: its far corner */
					double sl = (fabs(na[(a + 1) % 3]) + fabs(na[(a + 2) % 3])) / fabs(na[a]);
					pt->radius = (float)(1.1 * 0.5 * b->h * sqrt(2 + sl * sl));
					pt->axis = (uint32_t)a;
				}
			}
		}
	}
}

int hull_build(const struct hull_view *views, size_t n, const struct hull_opts *opts,
	       struct hull *h, struct vt_err *err)
{
	struct hull_opts o;
	struct build b;
	bool *use = NULL;
	struct sview *sv = NULL;
	double (*rect)[4] = NULL;
	size_t n_use = 0;
	int rc = 0;

	memset(h, 0, sizeof(*h));
	memset(&b, 0, sizeof(b));
	if (opts)
		o = *opts;
	else
		hull_opts_default(&o);
	if (!o.resolution)
		o.resolution = 128;
	if (o.threshold <= 0 || o.threshold >= 1)
		o.threshold = 0.5;
	if (!n || !views)
		return vt_errf(err, -VT_EMISSING, "hull: no viewpoint");
	if (n > HULL_MAX_VIEWS)
		return vt_errf(err, -VT_ERANGE, "hull: %zu viewpoints (at most %d)", n, HULL_MAX_VIEWS);
	if (o.resolution < HULL_MIN_RESOLUTION || o.resolution > HULL_MAX_RESOLUTION)
		return vt_errf(err, -VT_ERANGE, "hull: resolution %zu outside [%d, %d]", o.resolution,
			       HULL_MIN_RESOLUTION, HULL_MAX_RESOLUTION);
	use = calloc(n, sizeof(bool));
	if (!use)
		return -ENOMEM;
	if ((rc = usable_views(views, n, o.threshold, use, &n_use, err)))
		goto out;
	if (!n_use) {
		rc = vt_errf(err, -VT_EMISSING, "hull: every silhouette is empty");
		goto out;
	}
	sv = calloc(n, sizeof(*sv));
	rect = calloc(n, sizeof(*rect));
	if (!sv || !rect) {
		rc = -ENOMEM;
		goto out;
	}
	if ((rc = clean_silhouettes(views, n, use, o.threshold, sv, rect)))
		goto out;
	double bmin[3], bmax[3];
	if ((rc = coarse_box(views, n, use, rect, bmin, bmax, err)))
		goto out;
	double ext = fmax(bmax[0] - bmin[0], fmax(bmax[1] - bmin[1], bmax[2] - bmin[2]));
	b.h = ext / (double)o.resolution;
	for (int k = 0; k < 3; k++) {
		b.dim[k] = (uint32_t)fmax(2, ceil((bmax[k] - bmin[k]) / b.h));
		b.bmin[k] = bmin[k];
	}
	b.views = views;
	b.n_views = n;
	b.use = use;
	b.sv = sv;
	b.thr = o.threshold;
	size_t nvox = (size_t)b.dim[0] * b.dim[1] * b.dim[2];
	for (int a = 0; a < 3; a++) {
		size_t rays = (size_t)b.dim[(a + 1) % 3] * b.dim[(a + 2) % 3];
		b.ivl[a] = malloc(rays * MAX_IVL * sizeof(struct ivl));
		b.cnt[a] = calloc(rays, 1);
		if (!b.ivl[a] || !b.cnt[a]) {
			rc = -ENOMEM;
			goto out;
		}
	}
	b.occ = calloc(nvox, sizeof(float));
	b.occs = calloc(nvox, sizeof(float));
	if (!b.occ || !b.occs) {
		rc = -ENOMEM;
		goto out;
	}
	for (int a = 0; a < 3; a++) {
		b.axis = a;
		size_t rays = (size_t)b.dim[(a + 1) % 3] * b.dim[(a + 2) % 3];
		par_for(rays, 16, o.threads, ldi_rows, &b);
	}
	build_occupancy(&b);

	/* points from the interval endpoints, merged over the axes */
	size_t cap = 0;
	for (int a = 0; a < 3; a++) {
		size_t rays = (size_t)b.dim[(a + 1) % 3] * b.dim[(a + 2) % 3];
		for (size_t r = 0; r < rays; r++)
			cap += 2 * (size_t)b.cnt[a][r];
	}
	if (!cap) {
		rc = vt_errf(err, -VT_ERANGE, "hull: empty (the silhouette cones do not intersect)");
		goto out;
	}
	h->pt = malloc(cap * sizeof(struct hull_point));
	if (!h->pt) {
		rc = -ENOMEM;
		goto out;
	}
	endpoint_points(&b, h);
	h->n_views = n;
	h->vis_words = (n + 63) / 64;
	h->view = calloc(n, sizeof(struct hull_view_info));
	h->vis = calloc(h->n_points * h->vis_words, sizeof(uint64_t));
	h->occ = malloc(nvox);
	if (!h->view || !h->vis || !h->occ) {
		rc = -ENOMEM;
		goto out;
	}
	for (size_t v = 0; v < n; v++)
		h->view[v] = (struct hull_view_info){ views[v].pos, views[v].camera,
						      views[v].turntable_deg };
	for (size_t i = 0; i < nvox; i++)
		h->occ[i] = (uint8_t)lrint(fmin(1, fmax(0, b.occ[i])) * 255);
	for (int k = 0; k < 3; k++) {
		h->bmin[k] = b.bmin[k];
		h->bmax[k] = b.bmin[k] + b.dim[k] * b.h;
		h->dim[k] = b.dim[k];
	}
	h->spacing = b.h;
	h->resolution = (uint32_t)o.resolution;
	b.hull = h;
	par_for(h->n_points, 256, o.threads, vis_rows, &b);
out:
	for (int a = 0; a < 3; a++) {
		free(b.ivl[a]);
		free(b.cnt[a]);
	}
	free(b.occ);
	free(b.occs);
	for (size_t v = 0; sv && v < n; v++)
		free((void *)sv[v].m);
	free(sv);
	free(rect);
	free(use);
	if (rc)
		hull_free(h);
	return rc;
}
