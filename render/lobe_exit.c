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
	double l2 = v3_dot(qm, qm), l = sqrt(l2), w = size * size / (size * size + l2);
	if (!(l > 0) || !(w > 0))
		return q;
	struct vec3 c = v3_norm(v3_add(v3_scale(e, w), v3_scale(qm, (1 - w) / l)));
	return v3_madd(m, c, -l);
}
