#include "render/render.h"

#include <errno.h>
#include <stdatomic.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lib/monoclock.h"
#include "lib/parallel.h"
#include "render/lobe_table.h"
#include "render/raycast.h"
#include "render/relight.h"
#include "render/ulr.h"

#define DEG (VT_PI / 180.0)

void rnd_opts_default(struct rnd_opts *o)
{
	o->terms = RND_TERM_ALL;
	o->em_monitors = (1u << RIG_BACK) | (1u << RIG_BOTTOM);
	o->k = 4;
	o->threads = 0;
	o->term_out = NULL;
	o->no_rim_lobes = false;
}

/* ---- per-viewpoint lookups ------------------------------------------------ */

static void bilerp(const struct vt_image *im, double px, double py, size_t c0, size_t nc,
		   double *out)
{
	double x = px - 0.5, y = py - 0.5;
	long x0 = (long)floor(x), y0 = (long)floor(y);
	double fx = x - (double)x0, fy = y - (double)y0;
	for (size_t c = 0; c < nc; c++)
		out[c] = 0;
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			long xi = x0 + i, yj = y0 + j;
			xi = xi < 0 ? 0 : xi >= (long)im->width ? (long)im->width - 1 : xi;
			yj = yj < 0 ? 0 : yj >= (long)im->height ? (long)im->height - 1 : yj;
			double w = (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
			if (w == 0)
				continue;
			const float *p = img_px(im, (size_t)xi, (size_t)yj);
			for (size_t c = 0; c < nc; c++)
				out[c] += w * p[c0 + c];
		}
}

static bool project_in(const struct rnd_view *v, struct vec3 p, double *px, double *py)
{
	return rig_camera_project(&v->cam, p, px, py) && *px >= 0 && *py >= 0 &&
	       *px < (double)v->cam.width && *py < (double)v->cam.height;
}

/* A lobe reprojected into directions from the surface point (object frame). */
struct rlobe {
	double a[3];
	struct vec3 c, major;
	double s_major, s_minor;
};

static double angle_between(struct vec3 a, struct vec3 b)
{
	return acos(fmax(-1.0, fmin(1.0, v3_dot(a, b))));
}

/*
 * A lobe seen from P: centre direction c and the directions d1, d2 to its
 * major and minor 1-sigma points give its opening angles and major axis.
 */
static void lobe_angles(struct vec3 c, struct vec3 d1, struct vec3 d2, struct rlobe *r)
{
	r->c = c;
	r->s_major = angle_between(c, d1);
	r->s_minor = angle_between(c, d2);
	struct vec3 mj = v3_sub(d1, v3_scale(c, v3_dot(d1, c)));
	if (v3_len(mj) < 1e-12)
		v3_basis(c, &mj, &d2);
	mj = v3_norm(mj);
	if (r->s_minor > r->s_major) {
		double s = r->s_minor;
		r->s_minor = r->s_major;
		r->s_major = s;
		mj = v3_norm(v3_cross(c, mj));
	}
	/* a fixed sign for the (unsigned) major axis, so frames of like lobes agree */
	struct vec3 ref = fabs(c.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0);
	if (v3_dot(mj, ref) < 0)
		mj = v3_neg(mj);
	r->major = mj;
}

/* paper §6.2: the monitor Gaussian G seen from P as a centre direction and opening angles */
static void reproject(const struct mon_frame *f, const struct em_lobe *l, struct vec3 p,
		      struct rlobe *r)
{
	double pitch = f->pitch, ct = cos(l->theta), st = sin(l->theta);
	struct vec3 m0 = v3_add(f->o, v3_add(v3_scale(f->u, l->u * pitch), v3_scale(f->v, l->v * pitch)));
	struct vec3 e1 = v3_add(v3_scale(f->u, ct), v3_scale(f->v, st));
	struct vec3 e2 = v3_add(v3_scale(f->u, -st), v3_scale(f->v, ct));
	struct vec3 c = v3_norm(v3_sub(m0, p));
	struct vec3 d1 = v3_norm(v3_sub(v3_madd(m0, e1, l->sigma_major * pitch), p));
	struct vec3 d2 = v3_norm(v3_sub(v3_madd(m0, e2, l->sigma_minor * pitch), p));
	for (int k = 0; k < 3; k++)
		r->a[k] = isfinite(l->a[k]) ? fmax(0, l->a[k]) : 0;
	lobe_angles(c, d1, d2, r);
}

/* reproject() from a table lobe: the same geometry, already on the monitor in 3D */
static void reproject_table(const struct rnd_lobe *l, struct vec3 p, struct rlobe *r)
{
	struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]);
	struct vec3 c = v3_norm(v3_sub(m0, p));
	struct vec3 d1 = v3_norm(v3_sub(v3_add(m0, v3(l->e1[0], l->e1[1], l->e1[2])), p));
	struct vec3 d2 = v3_norm(v3_sub(v3_add(m0, v3(l->e2[0], l->e2[1], l->e2[2])), p));
	for (int k = 0; k < 3; k++)
		r->a[k] = l->a[k];
	lobe_angles(c, d1, d2, r);
}

static struct quat frame_quat(struct vec3 c, struct vec3 mj)
{
	struct vec3 y = v3_cross(c, mj);
	struct mat3 m = { { { mj.x, y.x, c.x }, { mj.y, y.y, c.y }, { mj.z, y.z, c.z } } };
	return q_from_m3(&m);
}


/* The frame of viewpoint v's monitor; -VT_EMISSING without that monitor. */
static int lobe_frame(const struct rnd_view *v, int monitor, struct mon_frame *f)
{
	if (monitor != RIG_BACK && monitor != RIG_BOTTOM)
		return -VT_EMISSING;
	view_frame(v, monitor, f);
	if (!(f->pitch > 0) || !(f->w_px > 0) || !(f->h_px > 0))
		return -VT_EMISSING;
	return 0;
}

int rnd_lobe_direction(const struct rnd_view *v, int monitor, const struct em_lobe *l,
		       struct vec3 p, struct vec3 *dir, double *s_major, double *s_minor)
{
	struct mon_frame f;
	struct rlobe r;
	int rc = lobe_frame(v, monitor, &f);
	if (rc)
		return rc;
	reproject(&f, l, p, &r);
	*dir = r.c;
	*s_major = r.s_major;
	*s_minor = r.s_minor;
	return 0;
}

/* x turned by the least rotation that takes unit a to unit b (x itself when they are opposite). */
static struct vec3 rotate_a_to_b(struct vec3 a, struct vec3 b, struct vec3 x)
{
	struct vec3 w = v3_cross(a, b);
	double c = v3_dot(a, b);
	if (c <= -1 + 1e-9)
		return x;
	return v3_add(v3_add(v3_scale(x, c), v3_cross(w, x)), v3_scale(w, v3_dot(w, x) / (1 + c)));
}

/*
 * A reflective lobe measured along view ray vj carried to the eye's ray ve
 * (render.h): turned with the mirror ray. False when the carried centre no
 * longer falls on the monitor (within the margin rnd_lobe_ok allows), seen from p.
 */
static bool carry_reflected(const struct mon_frame *f, struct vec3 p, struct vec3 n, struct vec3 vj,
			    struct vec3 ve, struct rlobe *r)
{
	struct vec3 a = v3_reflect(vj, n), b = v3_reflect(ve, n);
	if (v3_dot(a, b) >= 1 - 1e-15)
		return true; /* the eye is on the view's ray: the lobe as measured */
	r->c = v3_norm(rotate_a_to_b(a, b, r->c));
	struct vec3 mj = rotate_a_to_b(a, b, r->major);
	mj = v3_sub(mj, v3_scale(r->c, v3_dot(mj, r->c)));
	if (v3_len(mj) < 1e-12) {
		struct vec3 b2;
		v3_basis(r->c, &mj, &b2);
	}
	mj = v3_norm(mj);
	struct vec3 ref = fabs(r->c.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0);
	r->major = v3_dot(mj, ref) < 0 ? v3_neg(mj) : mj;
	struct vec3 nm = v3_cross(f->u, f->v);
	double den = v3_dot(r->c, nm);
	if (fabs(den) < 1e-12)
		return false;
	double t = v3_dot(v3_sub(f->o, p), nm) / den;
	if (!(t > 0))
		return false;
	struct vec3 q = v3_sub(v3_madd(p, r->c, t), f->o);
	double u = v3_dot(q, f->u) / f->pitch, w = v3_dot(q, f->v) / f->pitch;
	return u >= -0.25 * f->w_px && u <= 1.25 * f->w_px && w >= -0.25 * f->h_px &&
	       w <= 1.25 * f->h_px;
}

int rnd_lobe_carried(const struct rnd_view *v, int monitor, const struct em_lobe *l, struct vec3 p,
		     struct vec3 n, struct vec3 eye, struct vec3 *dir, bool *reflective)
{
	struct mon_frame f;
	struct rlobe r;
	int rc = lobe_frame(v, monitor, &f);
	if (rc)
		return rc;
	reproject(&f, l, p, &r);
	*reflective = v3_dot(r.c, n) >= 0;
	if (*reflective &&
	    !carry_reflected(&f, p, n, v3_norm(v3_sub(p, v->cam.center)), v3_norm(v3_sub(p, eye)), &r))
		return -VT_ERANGE;
	*dir = r.c;
	return 0;
}

/*
 * The lobes of pixel (x, y) of the view's matte on `monitor` classified
 * against n: out[0] reflective (carried to the eye's mirror ray), out[1]
 * transmissive.
 */
static void classify(const struct rnd_view *v, int monitor, size_t x, size_t y, struct vec3 p,
		     struct vec3 n, struct vec3 eye, struct rlobe out[2], bool have[2])
{
	struct mon_frame fr;
	struct vec3 vj = v3_norm(v3_sub(p, v->cam.center)), ve = v3_norm(v3_sub(p, eye));
	const struct vt_image *em = view_em(v, monitor);
	const struct rnd_lobe_table *t = &v->lobes[monitor];
	bool table = t->first && t->src == em->data && t->w == em->width && t->h == em->height;
	struct em_fit f;
	int count;
	size_t i0 = 0;
	view_frame(v, monitor, &fr);
	if (table) {
		i0 = t->first[y * t->w + x];
		count = (int)(t->first[y * t->w + x + 1] - i0);
	} else {
		em_unpack(img_px(em, x, y), &f);
		count = f.count;
	}
	have[0] = have[1] = false;
	for (int i = 0; i < count; i++) {
		struct rlobe r;
		if (table) {
			reproject_table(&t->lobe[i0 + (size_t)i], p, &r);
		} else {
			if (!rnd_lobe_ok(&fr, &f.lobe[i]))
				continue;
			reproject(&fr, &f.lobe[i], p, &r);
		}
		int cls = v3_dot(r.c, n) >= 0 ? 0 : 1; /* phi <= 90 deg: reflective */
		if (cls == 0 && !carry_reflected(&fr, p, n, vj, ve, &r))
			continue; /* its light is C''s now */
		double sum = r.a[0] + r.a[1] + r.a[2];
		if (have[cls] && out[cls].a[0] + out[cls].a[1] + out[cls].a[2] >= sum)
			continue;
		out[cls] = r;
		have[cls] = true;
	}
}

/* ---- shading -------------------------------------------------------------- */

/* A pixel's centre ray against the hull: depth, nearest disk, blended normal. */
struct pix_hit {
	float t;                /* < 0: the ray missed */
	uint32_t point;
	float n[3];
};

struct shade_ctx {
	struct rnd_model *m;
	const struct env_map *env;
	const struct rig_camera *cam;
	double tt_deg;
	struct mat3 to_obj, to_lab;
	struct vec3 eye;        /* object frame */
	struct rnd_opts o;
	struct vt_image *out, *alpha;
	struct pix_hit *hits;   /* W x H: the centre ray's first hull hit */
	size_t *obj_rows, *unseen_rows;
	long only_view;         /* rnd_composite_view: that view alone, pixel-exact */
};

#define MAX_TAPS (4 * ULR_MAX_K)

/*
 * C'' from blended reflective and transmissive lobes (eq. 7). Each viewpoint
 * contributes the lobes of the 4 pixels around P's projection with bilinear
 * weights (times its ULR weight), so the matte is interpolated across pixels
 * as well as across viewpoints; at a pixel centre that is the pixel alone.
 */
static void env_term(const struct shade_ctx *s, int monitor, struct vec3 p, struct vec3 n,
		     const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
		     double rgb[3])
{
	struct rlobe lob[MAX_TAPS][2];
	bool have[MAX_TAPS][2];
	double tw[MAX_TAPS];
	size_t nt = 0;

	rgb[0] = rgb[1] = rgb[2] = 0;
	for (size_t j = 0; j < nv; j++) {
		const struct rnd_view *v = &s->m->view[vi[j]];
		const struct vt_image *em = view_em(v, monitor);
		double fx = pxy[j][0] - 0.5, fy = pxy[j][1] - 0.5;
		long x0 = (long)floor(fx), y0 = (long)floor(fy);
		double ax = fx - (double)x0, ay = fy - (double)y0;
		for (int k = 0; k < 4; k++) {
			double bw = ((k & 1) ? ax : 1 - ax) * ((k & 2) ? ay : 1 - ay);
			long x = x0 + (k & 1), y = y0 + ((k >> 1) & 1);
			if (bw <= 1e-9)
				continue;
			x = x < 0 ? 0 : x >= (long)em->width ? (long)em->width - 1 : x;
			y = y < 0 ? 0 : y >= (long)em->height ? (long)em->height - 1 : y;
			/* a diffuse pixel's monitor light is its Lambertian term in C' (relight.h) */
			double gd = v->smooth.data && !s->m->no_extrapolation
					    ? img_px(&v->smooth, (size_t)x, (size_t)y)[0] : 0;
			if (gd >= 1)
				continue;
			classify(v, monitor, (size_t)x, (size_t)y, p, n, s->eye, lob[nt], have[nt]);
			tw[nt++] = w[j] * bw * (1 - gd);
		}
	}
	for (int cls = 0; cls < 2; cls++) {
		double a[3] = { 0, 0, 0 }, wsum = 0, smaj = 0, smin = 0;
		struct vec3 c = v3(0, 0, 0);
		struct quat q[MAX_TAPS];
		double qw[MAX_TAPS];
		int nq = 0;
		for (size_t j = 0; j < nt; j++) {
			if (!have[j][cls])
				continue;
			const struct rlobe *l = &lob[j][cls];
			double lum = l->a[0] + l->a[1] + l->a[2];
			for (int k = 0; k < 3; k++)
				a[k] += tw[j] * l->a[k];
			c = v3_madd(c, l->c, tw[j] * fmax(lum, 1e-12));
			smaj += tw[j] * l->s_major;
			smin += tw[j] * l->s_minor;
			wsum += tw[j];
			q[nq] = frame_quat(l->c, l->major);
			qw[nq++] = tw[j];
		}
		if (wsum <= 0 || a[0] + a[1] + a[2] <= 0)
			continue;
		c = v3_norm(c);
		struct quat qm = nq == 1 ? q[0] : q_weighted_mean(q, qw, nq);
		struct mat3 fm = q_to_m3(qm);
		struct vec3 mj = v3(fm.m[0][0], fm.m[1][0], fm.m[2][0]);
		mj = v3_sub(mj, v3_scale(c, v3_dot(mj, c)));
		if (v3_len(mj) < 1e-9) {
			struct vec3 b2;
			v3_basis(c, &mj, &b2);
		}
		struct env_lobe g = { .centre = m3_apply(&s->to_lab, c),
				      .major = m3_apply(&s->to_lab, v3_norm(mj)),
				      .sigma_major = smaj / wsum,
				      .sigma_minor = smin / wsum };
		double e[3];
		env_gauss(s->env, &g, e);
		for (int k = 0; k < 3; k++)
			rgb[k] += a[k] * e[k];
	}
}

/* First pass: every pixel's centre ray cast against the hull. */
static void cast_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct shade_ctx *s = ctx;
	(void)thread;
	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < s->out->width; x++) {
			struct vec3 o, d;
			struct ray_hit hit;
			struct pix_hit *ph = &s->hits[y * s->out->width + x];
			rig_camera_ray(s->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			if (!ray_cast(&s->m->hull, s->m->grid, m3_apply(&s->to_obj, o), m3_apply(&s->to_obj, d),
				  &hit)) {
				ph->t = -1;
				continue;
			}
			ph->t = (float)hit.t;
			ph->point = (uint32_t)hit.point;
			ph->n[0] = (float)hit.n.x;
			ph->n[1] = (float)hit.n.y;
			ph->n[2] = (float)hit.n.z;
		}
}

/*
 * The surface point to shade pixel (x, y) at: its own centre ray's hit, or,
 * for a pixel whose centre just misses the hull (*own false: a rim pixel),
 * its centre ray at the depth of the nearest hit among its 8 neighbours (that
 * neighbour's disk, normal and visibility). The mattes say how much of such a
 * pixel is covered: without this every partly covered pixel outside the
 * hull's outline got alpha 0 (novel views lost ~5 % of their coverage, half
 * the rim deficit; the rest is the hull of sparse positions standing outside
 * the object). From a captured viewpoint the point still projects to the
 * pixel's own centre, so the matte is reproduced. False if neither the pixel
 * nor a neighbour meets the hull.
 */
static bool pixel_hit(const struct shade_ctx *s, size_t x, size_t y, struct vec3 oo, struct vec3 dd,
		      struct ray_hit *hit, bool *own, size_t *qx, size_t *qy)
{
	size_t w = s->out->width, h = s->out->height;
	const struct pix_hit *ph = &s->hits[y * w + x];
	*own = ph->t >= 0;
	*qx = x;
	*qy = y;
	if (!*own) {
		ph = NULL;
		for (int j = -1; j <= 1; j++)
			for (int i = -1; i <= 1; i++) {
				long xi = (long)x + i, yj = (long)y + j;
				if (xi < 0 || yj < 0 || xi >= (long)w || yj >= (long)h)
					continue;
				const struct pix_hit *q = &s->hits[(size_t)yj * w + (size_t)xi];
				if (q->t >= 0 && (!ph || q->t < ph->t)) {
					ph = q;
					*qx = (size_t)xi;
					*qy = (size_t)yj;
				}
			}
		if (!ph)
			return false;
	}
	hit->t = ph->t;
	hit->point = ph->point;
	hit->p = v3_madd(oo, dd, ph->t);
	hit->n = v3(ph->n[0], ph->n[1], ph->n[2]);
	return true;
}

/* Per-thread candidate lists of shade_point (n_views each). */
struct shade_scratch {
	struct vec3 *cen, *cen_em[2];
	size_t *cand, *cand_em[2];
};

/*
 * The terms of the surface point `hit` seen through pixel (x, y): the blended
 * alpha, alpha C' and, when `lobes`, alpha C'' per monitor (e[RIG_BACK],
 * e[RIG_BOTTOM]; 0 for a monitor the options leave out). *unseen: no
 * viewpoint's visibility bit holds the point (the fallback was used).
 */
static void shade_point(const struct shade_ctx *s, struct shade_scratch *sc, size_t x, size_t y,
			const struct ray_hit *hit, bool lobes, double *al_out, double c1[3], double e[2][3],
			bool *unseen)
{
	struct rnd_model *m = s->m;
	const struct hull *h = &m->hull;
	size_t nvw = h->n_views;
	unsigned mons = s->o.em_monitors ? s->o.em_monitors : (1u << RIG_BACK) | (1u << RIG_BOTTOM);
	size_t nc = 0, nce[2] = { 0, 0 }, vi[ULR_MAX_K], vie[2][ULR_MAX_K];
	double w[ULR_MAX_K], we[2][ULR_MAX_K], pxy[ULR_MAX_K][2], pxye[2][ULR_MAX_K][2], al = 0;
	size_t nsel = 0, nsel_e[2] = { 0, 0 };

	*unseen = false;
	c1[0] = c1[1] = c1[2] = 0;
	for (int mo = 0; mo < 2; mo++)
		e[mo][0] = e[mo][1] = e[mo][2] = 0;
	if (s->only_view >= 0) {
		vi[0] = (size_t)s->only_view;
		w[0] = 1;
		pxy[0][0] = (double)x + 0.5;
		pxy[0][1] = (double)y + 0.5;
		nsel = 1;
		for (int mo = 0; mo < 2; mo++) {
			vie[mo][0] = vi[0];
			we[mo][0] = 1;
			pxye[mo][0][0] = pxy[0][0];
			pxye[mo][0][1] = pxy[0][1];
			nsel_e[mo] = view_em(&m->view[vi[0]], mo)->data ? 1 : 0;
		}
	} else {
		for (int pass = 0; pass < 2 && !nc; pass++) {
			for (size_t hv = 0; hv < nvw; hv++) {
				long v = m->hull_to_view[hv];
				double qx, qy;
				if (v < 0)
					continue;
				/* a viewpoint the eye sits on sees this point (it is the first hit) */
				if (pass == 0 && !hull_visible(h, hit->point, hv) &&
				    v3_len(v3_sub(m->view[v].cam.center, s->eye)) > 1e-6)
					continue;
				if (!project_in(&m->view[v], hit->p, &qx, &qy))
					continue;
				sc->cen[nc] = m->view[v].cam.center;
				sc->cand[nc++] = (size_t)v;
				for (int mo = 0; mo < 2; mo++)
					if (view_em(&m->view[v], mo)->data) {
						sc->cen_em[mo][nce[mo]] = m->view[v].cam.center;
						sc->cand_em[mo][nce[mo]++] = (size_t)v;
					}
			}
			if (pass == 0 && !nc)
				*unseen = true;
		}
		size_t id[ULR_MAX_K];
		nsel = ulr_weights(hit->p, s->eye, sc->cen, nc, s->o.k, id, w);
		for (size_t j = 0; j < nsel; j++) {
			vi[j] = sc->cand[id[j]];
			project_in(&m->view[vi[j]], hit->p, &pxy[j][0], &pxy[j][1]);
		}
		for (int mo = 0; mo < 2; mo++) {
			nsel_e[mo] = ulr_weights(hit->p, s->eye, sc->cen_em[mo], nce[mo], s->o.k, id, we[mo]);
			for (size_t j = 0; j < nsel_e[mo]; j++) {
				vie[mo][j] = sc->cand_em[mo][id[j]];
				project_in(&m->view[vie[mo][j]], hit->p, &pxye[mo][j][0], &pxye[mo][j][1]);
			}
		}
	}
	for (size_t j = 0; j < nsel; j++) {
		const struct rnd_view *v = &m->view[vi[j]];
		double a, c3[3];
		if (s->only_view >= 0)
			a = img_px(&v->alpha, x, y)[0];
		else
			bilerp(&v->alpha, pxy[j][0], pxy[j][1], 0, 1, &a);
		al += w[j] * a;
		if ((s->o.terms & RND_TERM_REFLECT) && v->relit.data) {
			if (s->only_view >= 0)
				for (int c = 0; c < 3; c++)
					c3[c] = img_px(&v->relit, x, y)[c];
			else
				bilerp(&v->relit, pxy[j][0], pxy[j][1], 0, 3, c3);
			for (int c = 0; c < 3; c++)
				c1[c] += w[j] * c3[c];
		}
	}
	for (int mo = 0; lobes && mo < 2; mo++)
		if ((s->o.terms & RND_TERM_ENVMATTE) && (mons & (1u << mo)) && nsel_e[mo])
			env_term(s, mo, hit->p, hit->n, vie[mo], we[mo], nsel_e[mo],
				 (const double(*)[2])pxye[mo], e[mo]);
	*al_out = fmin(1, fmax(0, al));
}

/*
 * A rim pixel's C'' (its centre ray misses the hull, a neighbour's does not;
 * pixel_hit): its point is not on a surface, so no lobe can be reprojected
 * from it, but the part of the pixel that is covered is the surface its
 * neighbour sees. So it gets that neighbour's C'' per unit of the
 * neighbour's alpha, times its own alpha: e[mo] = alpha e_q[mo] / alpha_q,
 * nothing when alpha_q < RND_RIM_MIN_ALPHA (a neighbour hardly covered says
 * little per unit alpha). Why: without it a rim pixel with alpha near 1 had
 * C' only and showed as a dark speck (test_render/test_novel_alpha: 24 of
 * 728 object pixels off their 3x3 median by > 50 %, all of them such rim
 * pixels).
 */
#define RND_RIM_MIN_ALPHA 0.25

static void rim_lobes(const struct shade_ctx *s, struct shade_scratch *sc, size_t qx, size_t qy,
		      double al, double e[2][3])
{
	const struct pix_hit *ph = &s->hits[qy * s->out->width + qx];
	struct vec3 o, d;
	struct ray_hit hit;
	double alq, c1[3];
	bool unseen;
	rig_camera_ray(s->cam, (double)qx + 0.5, (double)qy + 0.5, &o, &d);
	hit.t = ph->t;
	hit.point = ph->point;
	hit.p = v3_madd(m3_apply(&s->to_obj, o), m3_apply(&s->to_obj, d), ph->t);
	hit.n = v3(ph->n[0], ph->n[1], ph->n[2]);
	shade_point(s, sc, qx, qy, &hit, true, &alq, c1, e, &unseen);
	double f = alq >= RND_RIM_MIN_ALPHA ? al / alq : 0;
	for (int mo = 0; mo < 2; mo++)
		for (int c = 0; c < 3; c++)
			e[mo][c] *= f;
}

static void shade_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct shade_ctx *s = ctx;
	size_t nvw = s->m->hull.n_views;
	struct vec3 *cen = malloc(nvw * sizeof(*cen) * 3);
	size_t *cand = malloc(nvw * sizeof(size_t) * 3);
	if (!cen || !cand) {
		free(cen);
		free(cand);
		return; /* rows stay background; counted as no object */
	}
	/* per monitor: the candidates that have its matte */
	struct shade_scratch sc = { cen, { cen + nvw, cen + 2 * nvw }, cand, { cand + nvw, cand + 2 * nvw } };
	(void)thread;

	for (size_t y = begin; y < end; y++) {
		size_t n_obj = 0, n_unseen = 0;
		for (size_t x = 0; x < s->out->width; x++) {
			struct vec3 o, d, bgd;
			double bg[3], rgb[3], al, e[2][3];
			rig_camera_ray(s->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			bgd = d;
			env_lookup(s->env, bgd, bg);
			struct vec3 oo = m3_apply(&s->to_obj, o), dd = m3_apply(&s->to_obj, d);
			struct ray_hit hit;
			bool own, unseen;
			size_t qx, qy;
			float *px = img_px(s->out, x, y);
			float *tp = s->o.term_out ? img_px(s->o.term_out, x, y) : NULL;
			if (!pixel_hit(s, x, y, oo, dd, &hit, &own, &qx, &qy)) {
				for (int c = 0; c < 3; c++)
					px[c] = (float)bg[c];
				if (tp)
					for (int c = 0; c < 3; c++)
						tp[3 * RND_OUT_BACKGROUND + c] = (float)bg[c];
				if (s->alpha)
					img_px(s->alpha, x, y)[0] = 0;
				continue;
			}
			n_obj++;
			shade_point(s, &sc, x, y, &hit, own, &al, rgb, e, &unseen);
			n_unseen += unseen && own;
			if (!own && al > 0 && !s->o.no_rim_lobes)
				rim_lobes(s, &sc, qx, qy, al, e);
			if (tp)
				for (int c = 0; c < 3; c++)
					tp[3 * RND_OUT_REFLECT + c] = (float)rgb[c];
			for (int mo = 0; mo < 2; mo++)
				for (int c = 0; c < 3; c++) {
					rgb[c] += e[mo][c];
					if (tp) /* RND_OUT_EM_BACK + RIG_BACK, RND_OUT_EM_BOTTOM + RIG_BOTTOM */
						tp[3 * (RND_OUT_EM_BACK + mo) + c] = (float)e[mo][c];
				}
			if (tp)
				for (int c = 0; c < 3; c++)
					tp[3 * RND_OUT_BACKGROUND + c] = (float)((1 - al) * bg[c]);
			for (int c = 0; c < 3; c++) {
				double v = rgb[c] + (1 - al) * bg[c];
				px[c] = isfinite(v) ? (float)v : 0.0f;
			}
			if (s->alpha)
				img_px(s->alpha, x, y)[0] = (float)al;
		}
		s->obj_rows[y] = n_obj;
		s->unseen_rows[y] = n_unseen;
	}
	free(cen);
	free(cand);
}

struct relit_ctx {
	struct rnd_model *m;
	const struct env_map *env;
	double tt_deg;
	unsigned flags;
	struct relight_cells *cells; /* per thread */
	_Atomic int rc;
	char msg[256];               /* the first failure's message */
};

static void relit_views(void *ctx, size_t begin, size_t end, int thread)
{
	struct relit_ctx *c = ctx;
	for (size_t v = begin; v < end; v++) {
		struct rnd_view *vw = &c->m->view[v];
		struct vt_err e = { "" };
		img_free(&vw->relit);
		if (!vw->has_pca)
			continue;
		int rc = 0;
		if (!c->m->no_extrapolation && !vw->smooth.data)
			rc = relight_smoothness(&c->m->rig, &vw->pca, &vw->smooth, &e);
		if (!rc)
			rc = relight_view(&c->m->rig, &vw->pca, vw->turntable_deg, c->env, c->tt_deg, c->flags,
					  &c->cells[thread], c->m->no_extrapolation ? NULL : &vw->smooth,
					  &vw->relit, &e);
		int zero = 0;
		if (rc && atomic_compare_exchange_strong(&c->rc, &zero, rc))
			snprintf(c->msg, sizeof(c->msg), "viewpoint p%03d c%d: %s", vw->pos, vw->camera, e.msg);
	}
}

/* C' of every viewpoint for env at turntable angle tt_deg (cached). */
static int prepare_relit(struct rnd_model *m, const struct env_map *env, double tt_deg, int threads,
			 struct vt_err *err)
{
	if (m->relit_env == env->id && m->relit_tt_deg == tt_deg)
		return 0;
	/* with a monitor's environment mattes its directions are theirs (render/relight.h) */
	unsigned flags = 0;
	for (size_t v = 0; v < m->n_views; v++) {
		if (m->view[v].em.data)
			flags |= RELIGHT_SKIP_BACK;
		if (m->view[v].em_bottom.data)
			flags |= RELIGHT_SKIP_BOTTOM;
	}
	/* the cells depend on the angles and lights only: views of one position share them */
	struct relit_ctx c = { m, env, tt_deg, flags, NULL, 0, "" };
	int nt = threads > 0 ? threads : par_threads();
	c.cells = calloc((size_t)nt, sizeof(*c.cells));
	if (!c.cells)
		return -ENOMEM;
	par_for(m->n_views, 6, nt, relit_views, &c);
	for (int t = 0; t < nt; t++)
		relight_cells_free(&c.cells[t]);
	free(c.cells);
	if (c.rc)
		return vt_errf(err, c.rc, "%s", c.msg);
	m->relit_env = env->id;
	m->relit_tt_deg = tt_deg;
	return 0;
}

static int render_frame(struct rnd_model *m, const struct env_map *env,
			const struct rig_camera *cam, double tt_deg, const struct rnd_opts *opts,
			long only_view, struct vt_image *out, struct vt_image *alpha,
			struct rnd_stats *stats, struct vt_err *err)
{
	struct shade_ctx s;
	double t0 = mono_s();
	int rc;

	memset(&s, 0, sizeof(s));
	memset(out, 0, sizeof(*out));
	if (alpha)
		memset(alpha, 0, sizeof(*alpha));
	if (stats)
		memset(stats, 0, sizeof(*stats));
	if (!m || !m->grid || !m->hull.n_points)
		return vt_errf(err, -VT_EMISSING, "render: no hull loaded");
	if (!env || !env->n_levels)
		return vt_errf(err, -VT_EMISSING, "render: no environment map");
	if (!isfinite(tt_deg) || !cam->width || !cam->height || !(cam->fx > 0) || !(cam->fy > 0))
		return vt_errf(err, -VT_ERANGE, "render: bad camera or turntable angle");
	if (opts)
		s.o = *opts;
	else
		rnd_opts_default(&s.o);
	if (s.o.term_out)
		memset(s.o.term_out, 0, sizeof(*s.o.term_out));
	if (!s.o.k)
		s.o.k = 4;
	s.m = m;
	s.env = env;
	s.cam = cam;
	s.tt_deg = tt_deg;
	s.to_obj = m3_rot_z(-tt_deg * DEG);
	s.to_lab = m3_rot_z(tt_deg * DEG);
	s.eye = m3_apply(&s.to_obj, cam->center);
	s.only_view = only_view;
	double e[3] = { s.eye.x, s.eye.y, s.eye.z };
	if (hull_occupancy(&m->hull, e) > 0.5)
		return vt_errf(err, -VT_ERANGE,
			       "render: the camera at (%.1f, %.1f, %.1f) mm is inside the object's hull",
			       cam->center.x, cam->center.y, cam->center.z);
	if (s.o.terms & RND_TERM_ENVMATTE)
		rnd_model_floor_lobes(m, s.o.threads);
	if ((s.o.terms & RND_TERM_REFLECT) && (rc = prepare_relit(m, env, tt_deg, s.o.threads, err)))
		return rc;
	double t_prep = mono_s();
	if ((rc = img_alloc(out, cam->width, cam->height, 3, err)))
		return rc;
	if (alpha && (rc = img_alloc(alpha, cam->width, cam->height, 1, err)))
		goto fail;
	if (s.o.term_out &&
	    (rc = img_alloc(s.o.term_out, cam->width, cam->height, 3 * RND_N_OUT, err)))
		goto fail;
	s.out = out;
	s.alpha = alpha;
	s.obj_rows = calloc(cam->height, sizeof(size_t));
	s.unseen_rows = calloc(cam->height, sizeof(size_t));
	s.hits = calloc(cam->width * cam->height, sizeof(*s.hits));
	if (!s.obj_rows || !s.unseen_rows || !s.hits) {
		rc = -ENOMEM;
		goto fail;
	}
	double t_cast = mono_s();
	par_for(cam->height, 1, s.o.threads, cast_rows, &s);
	double t_shade = mono_s();
	par_for(cam->height, 1, s.o.threads, shade_rows, &s);
	if (stats) {
		stats->s_prepare = t_prep - t0;
		stats->s_cast = t_shade - t_cast;
		stats->s_shade = mono_s() - t_shade;
		for (size_t y = 0; y < cam->height; y++) {
			stats->object_pixels += s.obj_rows[y];
			stats->unseen += s.unseen_rows[y];
		}
		stats->seconds = mono_s() - t0;
	}
	free(s.obj_rows);
	free(s.unseen_rows);
	free(s.hits);
	return 0;
fail:
	free(s.obj_rows);
	free(s.unseen_rows);
	free(s.hits);
	img_free(out);
	if (alpha)
		img_free(alpha);
	if (s.o.term_out)
		img_free(s.o.term_out);
	return rc;
}

int rnd_render(struct rnd_model *m, const struct env_map *env, const struct rig_camera *cam,
	       double tt_deg, const struct rnd_opts *o, struct vt_image *out,
	       struct vt_image *alpha, struct rnd_stats *stats, struct vt_err *err)
{
	return render_frame(m, env, cam, tt_deg, o, -1, out, alpha, stats, err);
}

int rnd_composite_view(struct rnd_model *m, const struct env_map *env, size_t v, double tt_deg,
		       int terms, struct vt_image *out, struct vt_image *alpha, struct vt_err *err)
{
	struct rnd_opts o;
	struct rig_camera lab;
	if (!m || v >= m->n_views)
		return vt_errf(err, -VT_ERANGE, "composite: no viewpoint %zu", v);
	rnd_opts_default(&o);
	o.terms = terms;
	/* the view's camera back in the lab frame with the object at tt_deg */
	hull_camera_to_object(&m->view[v].cam, -tt_deg, &lab);
	return render_frame(m, env, &lab, tt_deg, &o, (long)v, out, alpha, NULL, err);
}

void rnd_orbit_camera(double az_deg, double el_deg, double dist_mm, size_t w, size_t h,
		      double fov_deg, struct rig_camera *cam)
{
	rig_orbit_camera(az_deg, el_deg, dist_mm, w, h, fov_deg, cam);
}

