/* lobe_table — lobes made ready for the renderer (lobe_table.h). */
#include "render/lobe_table.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "lib/parallel.h"
#include "render/lobe_exit.h"
#include "render/raycast.h"

bool rnd_lobe_ok(const struct mon_frame *f, const struct em_lobe *l)
{
	double mw = f->w_px, mh = f->h_px, diag = hypot(mw, mh);
	for (int c = 0; c < 3; c++)
		if (!(l->a[c] >= 0 && l->a[c] <= RND_MAX_AMPLITUDE))
			return false;
	if (!isfinite(l->u) || !isfinite(l->v) || !isfinite(l->theta))
		return false;
	if (l->u < -0.25 * mw || l->u > 1.25 * mw || l->v < -0.25 * mh || l->v > 1.25 * mh)
		return false;
	return l->sigma_minor >= 0 && l->sigma_major >= 0 && l->sigma_major <= diag;
}

static double ncdf(double z)
{
	return 0.5 * erfc(-z * M_SQRT1_2);
}

/*
 * Mass and moments of a Gaussian on the monitor: y given x is normal (mean
 * linear in x), so its cut to [0, Y] has closed-form moments, and x is
 * integrated over [0, X] within 7 sigma by Simpson's rule; x is the axis of
 * the larger variance (the smoother integrand).
 */
bool rnd_lobe_on_monitor(const struct mon_frame *f, struct em_lobe *l)
{
	double ct = cos(l->theta), st = sin(l->theta);
	double a = l->sigma_major * l->sigma_major, b = l->sigma_minor * l->sigma_minor;
	double suu = a * ct * ct + b * st * st, svv = a * st * st + b * ct * ct, suv = (a - b) * ct * st;
	double ru = 6 * sqrt(suu), rv = 6 * sqrt(svv);
	if (l->u - ru >= 0 && l->u + ru <= f->w_px && l->v - rv >= 0 && l->v + rv <= f->h_px)
		return true;
	bool swap = svv > suu;
	double mx = swap ? l->v : l->u, my = swap ? l->u : l->v;
	double sxx = swap ? svv : suu, syy = swap ? suu : svv, sxy = suv;
	double X = swap ? f->h_px : f->w_px, Y = swap ? f->w_px : f->h_px;
	double sx = sqrt(fmax(sxx, 1e-12)), k = sxy / (sx * sx);
	double s = sqrt(fmax(syy - k * sxy, 1e-12));
	double x0 = fmax(0, mx - 7 * sx), x1 = fmin(X, mx + 7 * sx);
	if (!(x1 > x0))
		return false;
	enum { N = 64 };
	double h = (x1 - x0) / N, M = 0, Ex = 0, Exx = 0, Ey = 0, Eyy = 0, Exy = 0;
	for (int i = 0; i <= N; i++) {
		double x = x0 + h * i, w = (i == 0 || i == N ? 1 : i & 1 ? 4 : 2) * h / 3;
		double zx = (x - mx) / sx, px = w * exp(-0.5 * zx * zx) / (sx * sqrt(2 * VT_PI));
		double m = my + k * (x - mx), al = -m / s, be = (Y - m) / s;
		double Z = ncdf(be) - ncdf(al);
		if (!(Z > 1e-12))
			continue;
		double pa = exp(-0.5 * al * al) / sqrt(2 * VT_PI), pb = exp(-0.5 * be * be) / sqrt(2 * VT_PI);
		double r = (pa - pb) / Z, ey = m + s * r;
		double vy = s * s * fmax(0, 1 + (al * pa - be * pb) / Z - r * r);
		double q = px * Z;
		M += q;
		Ex += q * x;
		Exx += q * x * x;
		Ey += q * ey;
		Eyy += q * (vy + ey * ey);
		Exy += q * x * ey;
	}
	if (!(M >= 1e-4))
		return false;
	M = fmin(M, 1);
	double cx = Ex / M, cy = Ey / M;
	double vxx = fmax(Exx / M - cx * cx, 0), vyy = fmax(Eyy / M - cy * cy, 0), vxy = Exy / M - cx * cy;
	double s00 = swap ? vyy : vxx, s11 = swap ? vxx : vyy, s01 = vxy;
	for (int c = 0; c < 3; c++)
		l->a[c] *= M;
	l->u = swap ? cy : cx;
	l->v = swap ? cx : cy;
	double tr = 0.5 * (s00 + s11), disc = hypot(0.5 * (s00 - s11), s01);
	l->sigma_major = sqrt(fmax(tr + disc, EM_SIGMA_MIN * EM_SIGMA_MIN));
	l->sigma_minor = sqrt(fmax(tr - disc, EM_SIGMA_MIN * EM_SIGMA_MIN));
	l->theta = 0.5 * atan2(2 * s01, s00 - s11);
	if (l->theta <= -VT_PI / 2)
		l->theta += VT_PI;
	return true;
}

double rnd_lobe_mass_round(const struct mon_frame *f, double u, double v, double s)
{
	double r = 6 * s;
	if (u - r >= 0 && u + r <= f->w_px && v - r >= 0 && v + r <= f->h_px)
		return 1;
	/* u over rnd_lobe_on_monitor's 7-sigma range (none: nothing on the monitor), v over [0, h_px] */
	double x0 = fmax(0, u - 7 * s), x1 = fmin(f->w_px, u + 7 * s);
	if (!(x1 > x0))
		return 0;
	double M = (ncdf((x1 - u) / s) - ncdf((x0 - u) / s)) * (ncdf((f->h_px - v) / s) - ncdf(-v / s));
	return M >= 1e-4 ? fmin(M, 1) : 0;
}

/* The valid lobe centre of pixel (x, y) of matte em nearest to (u, v); false if none. */
static bool nearest_centre(const struct vt_image *em, const struct mon_frame *fr, long x, long y,
			   double u, double v, double *cu, double *cv)
{
	struct em_fit f;
	double best = INFINITY;
	if (x < 0 || y < 0 || x >= (long)em->width || y >= (long)em->height)
		return false;
	em_unpack(img_px(em, (size_t)x, (size_t)y), &f);
	for (int i = 0; i < f.count; i++) {
		const struct em_lobe *l = &f.lobe[i];
		double d = hypot(l->u - u, l->v - v);
		if (rnd_lobe_ok(fr, l) && d < best) {
			best = d;
			*cu = l->u;
			*cv = l->v;
		}
	}
	return isfinite(best);
}

/*
 * Raise lobe l of pixel (x, y) to at least its pixel's footprint on the
 * monitor (render.h): F = J J^T / 12, J the change of the lobe centre per
 * image pixel (central differences to the nearest lobe centres of the
 * neighbours, one-sided where a neighbour has none), and Sigma' = Sigma +
 * (F - Sigma)_+, the positive part of the difference: the least change that
 * makes Sigma' >= Sigma and Sigma' >= F. Centres and amplitudes are kept.
 */
static void floor_lobe(const struct vt_image *em, const struct mon_frame *fr, size_t x, size_t y,
		       struct em_lobe *l)
{
	double J[2][2]; /* J[k][axis]: d(u, v)_k / d(x, y)_axis */
	for (int ax = 0; ax < 2; ax++) {
		long dx = ax == 0, dy = ax == 1;
		double up = 0, vp = 0, um = 0, vm = 0;
		bool p = nearest_centre(em, fr, (long)x + dx, (long)y + dy, l->u, l->v, &up, &vp);
		bool m = nearest_centre(em, fr, (long)x - dx, (long)y - dy, l->u, l->v, &um, &vm);
		double h = p && m ? 0.5 : 1;
		if (!p) {
			up = l->u;
			vp = l->v;
		}
		if (!m) {
			um = l->u;
			vm = l->v;
		}
		J[0][ax] = h * (up - um);
		J[1][ax] = h * (vp - vm);
	}
	double f00 = (J[0][0] * J[0][0] + J[0][1] * J[0][1]) / 12;
	double f11 = (J[1][0] * J[1][0] + J[1][1] * J[1][1]) / 12;
	double f01 = (J[0][0] * J[1][0] + J[0][1] * J[1][1]) / 12;
	double ct = cos(l->theta), st = sin(l->theta);
	double a = l->sigma_major * l->sigma_major, b = l->sigma_minor * l->sigma_minor;
	double s00 = a * ct * ct + b * st * st, s11 = a * st * st + b * ct * ct, s01 = (a - b) * ct * st;
	/* D = F - Sigma = l1 e1 e1^T + l2 e2 e2^T; keep the positive eigenvalues */
	double d00 = f00 - s00, d11 = f11 - s11, d01 = f01 - s01;
	double tr = 0.5 * (d00 + d11), disc = hypot(0.5 * (d00 - d11), d01);
	double l1 = tr + disc, l2 = tr - disc;
	if (!(l1 > 0))
		return;
	double phi = 0.5 * atan2(2 * d01, d00 - d11), ex = cos(phi), ey = sin(phi);
	s00 += l1 * ex * ex + fmax(0, l2) * ey * ey;
	s11 += l1 * ey * ey + fmax(0, l2) * ex * ex;
	s01 += (l1 - fmax(0, l2)) * ex * ey;
	tr = 0.5 * (s00 + s11);
	disc = hypot(0.5 * (s00 - s11), s01);
	l->sigma_major = sqrt(tr + disc);
	l->sigma_minor = sqrt(fmax(tr - disc, l->sigma_minor * l->sigma_minor));
	l->theta = 0.5 * atan2(2 * s01, s00 - s11);
	if (l->theta <= -VT_PI / 2)
		l->theta += VT_PI;
}

/*
 * Where pixel (x, y) of view v looks straight through onto monitor fr: (du,
 * dv) px on its plane; false if its centre ray does not meet the plane ahead.
 */
static bool straight_through(const struct rnd_view *v, const struct mon_frame *fr, size_t x, size_t y,
			     double *du, double *dv)
{
	struct vec3 o, d, nm = v3_cross(fr->u, fr->v);
	rig_camera_ray(&v->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
	double den = v3_dot(d, nm);
	if (fabs(den) < 1e-12)
		return false;
	double t = v3_dot(v3_sub(fr->o, o), nm) / den;
	if (!(t > 0))
		return false;
	struct vec3 q = v3_sub(v3_madd(o, d, t), fr->o);
	*du = v3_dot(q, fr->u) / fr->pitch;
	*dv = v3_dot(q, fr->v) / fr->pitch;
	return true;
}

/*
 * A partly covered pixel's matte holds its straight-through light: the fit
 * takes the whole response of the edge band (workers/em_run.h: D is not
 * stored, compositing adds no (1 - alpha) B), so the monitor seen past the
 * object is a lobe at the straight-through point D of amplitude 1 - alpha
 * (the monitor's own light, 1), merged with the light the edge refracts near
 * it. The renderer adds (1 - alpha) times the map along the pixel's ray
 * itself (render.h), so the lobe nearest D, within 3 of its sigmas and 2 px,
 * gives that up, per channel, down to 0. At the captured viewpoint the sum is
 * the matte's composite again, whatever the alpha's noise.
 */
static void drop_straight_through(const struct rnd_view *v, const struct mon_frame *fr, size_t x, size_t y,
				  struct em_lobe *lobe, const bool *keep, int n)
{
	double du, dv, best = INFINITY;
	int k = -1;
	if (!v->alpha.data || x >= v->alpha.width || y >= v->alpha.height)
		return;
	double a = img_px(&v->alpha, x, y)[0];
	if (!(a < 1) || !straight_through(v, fr, x, y, &du, &dv))
		return;
	a = fmax(a, 0);
	for (int i = 0; i < n; i++) {
		double d = hypot(lobe[i].u - du, lobe[i].v - dv);
		if (keep[i] && d <= fmax(3 * lobe[i].sigma_major, 2) && d < best)
			best = d, k = i;
	}
	if (k < 0)
		return;
	for (int c = 0; c < 3; c++)
		lobe[k].a[c] = fmax(0, lobe[k].a[c] - (1 - a));
}

/* The hull point and outward normal of the view's own ray through pixel (x, y); false if it misses. */
static bool view_hit(const struct rnd_model *m, const struct rnd_view *v, size_t x, size_t y, struct vec3 *p,
		     struct vec3 *n, struct vec3 *d)
{
	struct vec3 o;
	struct ray_hit h;
	if (!m->grid || m->no_exit_points)
		return false;
	rig_camera_ray(&v->cam, (double)x + 0.5, (double)y + 0.5, &o, d);
	*d = v3_norm(*d);
	if (!ray_cast(&m->hull, m->grid, o, *d, &h))
		return false;
	*p = h.p;
	*n = v3_norm(h.n);
	return true;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/*
 * The view's refractive index (render/lobe_exit.h): the median over the
 * transmissive lobes of every third pixel of every third row of the index
 * whose path points at the lobe; 0 when fewer than 5 lobes have one.
 */
static double view_eta(const struct rnd_model *m, const struct rnd_view *v, const struct rnd_lobe_table *t)
{
	size_t n = 0, cap = (t->w / 3 + 1) * (t->h / 3 + 1) * 2;
	double *eta = malloc(cap * sizeof(double)), med = 0;
	if (!eta)
		return 0;
	for (size_t y = 1; y < t->h; y += 3)
		for (size_t x = 1; x < t->w; x += 3) {
			size_t i = y * t->w + x;
			struct vec3 p, nn, d;
			if (t->first[i] == t->first[i + 1] || !view_hit(m, v, x, y, &p, &nn, &d))
				continue;
			for (uint32_t k = t->first[i]; k < t->first[i + 1] && n < cap; k++) {
				const struct rnd_lobe *l = &t->lobe[k];
				struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]);
				if (v3_dot(v3_sub(m0, p), nn) < 0 && rnd_exit_eta(&m->hull, m->grid, p, nn, d, m0, RND_EXIT_ETA_MIN, RND_EXIT_ETA_MAX, &eta[n]))
					n++;
			}
		}
	if (n >= 5) {
		qsort(eta, n, sizeof(double), cmp_double);
		med = n % 2 ? eta[n / 2] : 0.5 * (eta[n / 2 - 1] + eta[n / 2]);
	}
	free(eta);
	return med;
}

/*
 * The exit points of the table's transmissive lobes (rnd_lobe.q), each at
 * its own index near the view's, and their widths (rnd_exit_widths).
 */
static void exit_points(const struct rnd_model *m, const struct rnd_view *v, struct rnd_lobe_table *t,
			const struct mon_frame *fr)
{
	double eta = view_eta(m, v, t), size = rnd_exit_size(&m->hull);
	size_t n = t->first[t->w * t->h];
	/* whence each lobe is seen, x NaN: not transmissive; without memory, the matte's widths */
	struct vec3 *from = malloc((n + 1) * sizeof(struct vec3));
	for (size_t k = 0; from && k < n; k++)
		from[k].x = NAN;
	for (size_t y = 0; y < t->h; y++)
		for (size_t x = 0; x < t->w; x++) {
			size_t i = y * t->w + x;
			struct vec3 p, nn, d, q, e_dir;
			if (t->first[i] == t->first[i + 1] || !view_hit(m, v, x, y, &p, &nn, &d))
				continue;
			for (uint32_t k = t->first[i]; k < t->first[i + 1]; k++) {
				struct rnd_lobe *l = &t->lobe[k];
				struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]);
				double e;
				if (!(v3_dot(v3_sub(m0, p), nn) < 0))
					continue;
				if (from)
					from[k] = p;
				if (eta > 0 &&
				    rnd_exit_eta(&m->hull, m->grid, p, nn, d, m0, fmax(RND_EXIT_ETA_MIN, eta - RND_EXIT_ETA_SLACK),
						 fmin(RND_EXIT_ETA_MAX, eta + RND_EXIT_ETA_SLACK), &e) &&
				    rnd_exit_point(&m->hull, m->grid, p, nn, d, e, m0, &q, &e_dir)) {
					q = rnd_exit_from(q, e_dir, m0, size);
					l->q[0] = (float)q.x, l->q[1] = (float)q.y, l->q[2] = (float)q.z;
					if (from)
						from[k] = q;
				}
			}
		}
	if (from)
		rnd_exit_widths(t, fr, from, size);
	free(from);
}

/* The view's lobe table for a monitor, rebuilt when its matte is not the one it was built from. */
static void build_lobes(const struct rnd_model *m, struct rnd_view *v, int monitor, const struct mon_frame *fr)
{
	const struct vt_image *em = view_em(v, monitor);
	struct rnd_lobe_table *t = &v->lobes[monitor];
	if (t->src == em->data && t->w == em->width && t->h == em->height && t->first)
		return;
	free(t->first);
	free(t->lobe);
	memset(t, 0, sizeof(*t));
	size_t n = em->width * em->height, nl = 0;
	t->first = malloc((n + 1) * sizeof(uint32_t));
	t->lobe = malloc((2 * n + 1) * sizeof(struct rnd_lobe));
	if (!t->first || !t->lobe) {
		free(t->first);
		free(t->lobe);
		memset(t, 0, sizeof(*t));
		return; /* classify reads the matte itself */
	}
	for (size_t i = 0; i < n; i++) {
		struct em_fit f;
		t->first[i] = (uint32_t)nl;
		em_unpack(em->data + i * em->channels, &f);
		bool keep[EM_MAX_LOBES];
		for (int k = 0; k < f.count; k++)
			keep[k] = rnd_lobe_ok(fr, &f.lobe[k]) && rnd_lobe_on_monitor(fr, &f.lobe[k]);
		drop_straight_through(v, fr, i % em->width, i / em->width, f.lobe, keep, f.count);
		for (int k = 0; k < f.count; k++) {
			const struct em_lobe *l = &f.lobe[k];
			if (!keep[k] || !(l->a[0] + l->a[1] + l->a[2] > 0))
				continue;
			double pitch = fr->pitch, ct = cos(l->theta), st = sin(l->theta);
			struct vec3 m0 = v3_add(fr->o, v3_add(v3_scale(fr->u, l->u * pitch),
							     v3_scale(fr->v, l->v * pitch)));
			struct vec3 e1 = v3_scale(v3_add(v3_scale(fr->u, ct), v3_scale(fr->v, st)),
						  l->sigma_major * pitch);
			struct vec3 e2 = v3_scale(v3_add(v3_scale(fr->u, -st), v3_scale(fr->v, ct)),
						  l->sigma_minor * pitch);
			struct rnd_lobe *r = &t->lobe[nl++];
			for (int c = 0; c < 3; c++)
				r->a[c] = (float)(isfinite(l->a[c]) ? fmax(0, l->a[c]) : 0);
			r->m0[0] = (float)m0.x, r->m0[1] = (float)m0.y, r->m0[2] = (float)m0.z;
			r->e1[0] = (float)e1.x, r->e1[1] = (float)e1.y, r->e1[2] = (float)e1.z;
			r->e2[0] = (float)e2.x, r->e2[1] = (float)e2.y, r->e2[2] = (float)e2.z;
			r->q[0] = r->q[1] = r->q[2] = NAN;
		}
	}
	t->first[n] = (uint32_t)nl;
	t->w = em->width;
	t->h = em->height;
	t->src = em->data;
	exit_points(m, v, t, fr);
}

struct floor_ctx {
	struct rnd_model *m;
	int monitor;
};

static void floor_views(void *ctx, size_t begin, size_t end, int thread)
{
	const struct floor_ctx *c = ctx;
	(void)thread;
	for (size_t i = begin; i < end; i++) {
		struct rnd_view *v = &c->m->view[i];
		struct vt_image *em = c->monitor == RIG_BOTTOM ? &v->em_bottom : &v->em;
		struct mon_frame fr;
		if (!em->data)
			continue;
		view_frame(v, c->monitor, &fr);
		if (v->em_footprint[c->monitor]) {
			build_lobes(c->m, v, c->monitor, &fr);
			continue;
		}
		/* in place: the floor moves no centre, so neighbours read the same either way */
		for (size_t y = 0; y < em->height; y++)
			for (size_t x = 0; x < em->width; x++) {
				struct em_fit f;
				float *px = img_px(em, x, y);
				em_unpack(px, &f);
				bool changed = false;
				for (int k = 0; k < f.count; k++)
					if (rnd_lobe_ok(&fr, &f.lobe[k])) {
						struct em_lobe before = f.lobe[k];
						floor_lobe(em, &fr, x, y, &f.lobe[k]);
						changed |= memcmp(&before, &f.lobe[k], sizeof(before)) != 0;
					}
				if (changed)
					em_pack(&f, px);
			}
		v->em_footprint[c->monitor] = true;
		build_lobes(c->m, v, c->monitor, &fr);
	}
}

void rnd_model_floor_lobes(struct rnd_model *m, int threads)
{
	for (int mo = 0; mo < 2; mo++) {
		struct floor_ctx c = { m, mo };
		par_for(m->n_views, 1, threads, floor_views, &c);
	}
}
