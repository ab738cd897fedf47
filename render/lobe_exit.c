#include "render/lobe_exit.h"

#include <math.h>

/* Unit i refracted at unit normal nn facing it (i . nn < 0), ratio eta = n1 / n2; false on total reflection. */
static bool refract(struct vec3 i, struct vec3 nn, double eta, struct vec3 *t)
{
	double c = -v3_dot(nn, i), k = 1 - eta * eta * (1 - c * c);
	if (!(k >= 0))
		return false;
	*t = v3_norm(v3_add(v3_scale(i, eta), v3_scale(nn, eta * c - sqrt(k))));
	return true;
}

static double angle(struct vec3 a, struct vec3 b)
{
	return atan2(v3_len(v3_cross(a, b)), v3_dot(a, b));
}

/*
 * The hull's far side along p + s r (s > 0): the front-facing disk nearest
 * a point beyond the hull cast back along -r (ray_cast finds front faces
 * only). False if that is p itself or nothing.
 */
static bool far_side(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 r, struct vec3 *q,
		     struct vec3 *nq)
{
	double span = 0;
	for (int k = 0; k < 3; k++)
		span += (h->bmax[k] - h->bmin[k]) * (h->bmax[k] - h->bmin[k]);
	span = sqrt(span) + 1;
	struct ray_hit hit;
	if (!ray_cast(h, g, v3_madd(p, r, span), v3_neg(r), &hit))
		return false;
	if (!(hit.t < span - 0.5 * h->spacing))
		return false; /* back at p: the refracted ray leaves where it entered */
	*q = hit.p;
	*nq = v3_norm(hit.n);
	return true;
}

/* rnd_exit_at, and the exit direction e into *e */
static bool exit_path(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		      double eta, struct vec3 m, struct vec3 *q, struct vec3 *e, double *res)
{
	struct vec3 r, nq;
	if (!refract(d, n, 1 / eta, &r) || !far_side(h, g, p, r, q, &nq) || !refract(r, v3_neg(nq), eta, e))
		return false;
	struct vec3 qm = v3_sub(m, *q);
	if (!(v3_dot(qm, qm) > 0))
		return false;
	*res = angle(*e, qm);
	return true;
}

bool rnd_exit_at(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		 double eta, struct vec3 m, struct vec3 *q, double *res)
{
	struct vec3 e;
	return exit_path(h, g, p, n, d, eta, m, q, &e, res);
}

bool rnd_exit_eta(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		  struct vec3 m, double lo, double hi, double *eta)
{
	/* a coarse scan (the residual need not be unimodal over the range), then halving steps about the best */
	enum { N = 11, HALVINGS = 5 };
	double step = (hi - lo) / (N - 1), best = INFINITY, be = 0, res;
	struct vec3 q;
	for (int i = 0; i < N; i++) {
		double e = lo + step * i;
		if (rnd_exit_at(h, g, p, n, d, e, m, &q, &res) && res < best)
			best = res, be = e;
	}
	if (!isfinite(best))
		return false;
	for (int k = 0; k < HALVINGS; k++) {
		step *= 0.5;
		for (int s = -1; s <= 1; s += 2) {
			double e = be + s * step;
			if (e >= lo && e <= hi && rnd_exit_at(h, g, p, n, d, e, m, &q, &res) &&
			    res < best)
				best = res, be = e;
		}
	}
	*eta = be;
	return true;
}

bool rnd_exit_point(const struct hull *h, const struct ray_grid *g, struct vec3 p, struct vec3 n, struct vec3 d,
		    double eta, struct vec3 m, struct vec3 *q, struct vec3 *e)
{
	double res;
	struct vec3 e_;
	if (!exit_path(h, g, p, n, d, eta, m, q, &e_, &res))
		return false;
	if (e)
		*e = e_;
	struct vec3 pm = v3_sub(m, p), qm = v3_sub(m, *q);
	/* towards the monitor as from p, and the refraction explains the lobe better than p's direction does */
	return v3_dot(pm, qm) > 0 && res < angle(pm, qm);
}

/* How much the refraction says against the monitor's position, a lobe L (L^2: l2) from q: rnd_exit_from */
static double refraction_weight(double size, double l2)
{
	return size * size / (size * size + l2);
}

double rnd_exit_size(const struct hull *h)
{
	double s = 0;
	for (int k = 0; k < 3; k++)
		s += (h->bmax[k] - h->bmin[k]) * (h->bmax[k] - h->bmin[k]);
	return 0.5 * sqrt(s);
}

struct vec3 rnd_exit_from(struct vec3 q, struct vec3 e, struct vec3 m, double size)
{
	struct vec3 qm = v3_sub(m, q);
	double l2 = v3_dot(qm, qm), l = sqrt(l2), w = refraction_weight(size, l2);
	if (!(l > 0) || !(w > 0))
		return q;
	struct vec3 c = v3_norm(v3_add(v3_scale(e, w), v3_scale(qm, (1 - w) / l)));
	return v3_madd(m, c, -l);
}

/* The transmissive lobe of pixel (x, y) whose centre is nearest m0: its direction into *c; false if none. */
static bool neighbour_dir(const struct rnd_lobe_table *t, const struct vec3 *from, long x, long y, struct vec3 m0,
			  struct vec3 *c)
{
	if (x < 0 || y < 0 || (size_t)x >= t->w || (size_t)y >= t->h)
		return false;
	size_t i = (size_t)y * t->w + (size_t)x;
	double best = INFINITY;
	for (uint32_t k = t->first[i]; k < t->first[i + 1]; k++) {
		const struct rnd_lobe *l = &t->lobe[k];
		if (isnan(from[k].x))
			continue;
		struct vec3 m = v3(l->m0[0], l->m0[1], l->m0[2]), d = v3_sub(m, m0);
		if (v3_dot(d, d) < best)
			best = v3_dot(d, d), *c = v3_norm(v3_sub(m, from[k]));
	}
	return isfinite(best);
}

/*
 * The change of the lobe's direction over one pixel along (dx, dy), from
 * its neighbours' like lobes (central, else one-sided), into *g; false if
 * neither neighbour has one.
 */
static bool dir_step(const struct rnd_lobe_table *t, const struct vec3 *from, long x, long y, long dx, long dy,
		     struct vec3 m0, struct vec3 c, struct vec3 *g)
{
	struct vec3 a, b;
	bool ha = neighbour_dir(t, from, x - dx, y - dy, m0, &a), hb = neighbour_dir(t, from, x + dx, y + dy, m0, &b);
	if (ha && hb)
		*g = v3_scale(v3_sub(b, a), 0.5);
	else if (ha || hb)
		*g = ha ? v3_sub(c, a) : v3_sub(b, c);
	return ha || hb;
}

/*
 * The pixel's steps of the direction, as a box over the pixel (variance
 * 1/12), carried onto the monitor along the lobe's direction at the lobe's
 * distance, weigh w against the matte's own covariance there; its axes are
 * the eigenvectors of the 2 x 2 sum.
 */
void rnd_exit_widths(struct rnd_lobe_table *t, const struct mon_frame *fr, const struct vec3 *from, double size)
{
	struct vec3 nm = v3_norm(v3_cross(fr->u, fr->v));
	for (size_t y = 0; y < t->h; y++)
		for (size_t x = 0; x < t->w; x++)
			for (uint32_t k = t->first[y * t->w + x]; k < t->first[y * t->w + x + 1]; k++) {
				struct rnd_lobe *l = &t->lobe[k];
				if (isnan(from[k].x))
					continue;
				struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]), qm = v3_sub(m0, from[k]);
				double len = v3_len(qm), cn;
				if (!(len > 0))
					continue;
				struct vec3 c = v3_scale(qm, 1 / len), g[2];
				if (!(fabs(cn = v3_dot(c, nm)) > 1e-6) ||
				    !dir_step(t, from, (long)x, (long)y, 1, 0, m0, c, &g[0]) ||
				    !dir_step(t, from, (long)x, (long)y, 0, 1, m0, c, &g[1]))
					continue;
				/* covariances in the monitor's (u, v), mm^2: the steps' and the matte's */
				double sd[3] = { 0 }, sf[3] = { 0 };
				for (int j = 0; j < 2; j++) {
					struct vec3 dm = v3_scale(v3_sub(g[j], v3_scale(c, v3_dot(g[j], nm) / cn)), len);
					double a = v3_dot(dm, fr->u), b = v3_dot(dm, fr->v);
					sd[0] += a * a / 12, sd[1] += a * b / 12, sd[2] += b * b / 12;
				}
				for (int j = 0; j < 2; j++) {
					const float *e = j ? l->e2 : l->e1;
					struct vec3 ev = v3(e[0], e[1], e[2]);
					double a = v3_dot(ev, fr->u), b = v3_dot(ev, fr->v);
					sf[0] += a * a, sf[1] += a * b, sf[2] += b * b;
				}
				if (!(sd[0] + sd[2] < sf[0] + sf[2]))
					continue;
				double w = refraction_weight(size, len * len), s[3];
				for (int j = 0; j < 3; j++)
					s[j] = w * sd[j] + (1 - w) * sf[j];
				double tr = 0.5 * (s[0] + s[2]), df = 0.5 * (s[0] - s[2]), r = sqrt(df * df + s[1] * s[1]);
				double l1 = tr + r, l2 = fmax(0, tr - r), th = 0.5 * atan2(2 * s[1], s[0] - s[2]);
				struct vec3 a1 = v3_add(v3_scale(fr->u, cos(th)), v3_scale(fr->v, sin(th)));
				struct vec3 a2 = v3_add(v3_scale(fr->u, -sin(th)), v3_scale(fr->v, cos(th)));
				a1 = v3_scale(a1, sqrt(l1));
				a2 = v3_scale(a2, sqrt(l2));
				l->e1[0] = (float)a1.x, l->e1[1] = (float)a1.y, l->e1[2] = (float)a1.z;
				l->e2[0] = (float)a2.x, l->e2[1] = (float)a2.y, l->e2[2] = (float)a2.z;
			}
}
