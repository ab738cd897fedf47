/*
 * env_blend — C'' of one monitor at a surface point, blended over views
 * (paper §6.3 eq. 7): a view's taps (the lobes of the 4 matte pixels around
 * the point's projection, classified), their blend into one lobe per class
 * convolved with the map, the amplitudes per class that the imputation of a
 * missing matte needs (render.h), and a view's lobe amplitude at an image
 * point. render.c's shading calls it.
 */
#include "render/env_blend.h"

#include <math.h>
#include <string.h>

#include "render/lobe_table.h"

#define MAX_TAPS (4 * ULR_MAX_K)

static void view_taps(const struct rnd_blend_frame *f, int monitor, struct vec3 p, struct vec3 n, size_t vi,
		      const double pxy[2], bool full, struct rnd_tap_set *t)
{
	const struct rnd_view *v = &f->m->view[vi];
	const struct vt_image *em = view_em(v, monitor);
	double fx = pxy[0] - 0.5, fy = pxy[1] - 0.5;
	long x0 = (long)floor(fx), y0 = (long)floor(fy);
	double ax = fx - (double)x0, ay = fy - (double)y0;
	struct vec3 vj = v3_norm(v3_sub(p, v->cam.center)), ve = v3_norm(v3_sub(p, f->eye));
	struct rnd_classify_ctx cx;
	rnd_classify_begin(v, monitor, p, n, vj, ve, &cx);
	t->view = vi;
	t->nt = 0;
	t->full = full;
	t->quats = false;
	for (int k = 0; k < 4; k++) {
		double bw = ((k & 1) ? ax : 1 - ax) * ((k & 2) ? ay : 1 - ay);
		long x = x0 + (k & 1), y = y0 + ((k >> 1) & 1);
		if (bw <= 1e-9)
			continue;
		x = x < 0 ? 0 : x >= (long)em->width ? (long)em->width - 1 : x;
		y = y < 0 ? 0 : y >= (long)em->height ? (long)em->height - 1 : y;
		/* a diffuse pixel's monitor light is its Lambertian term in C' (relight.h) */
		double gd = v->smooth.data && !f->m->no_extrapolation ? img_px(&v->smooth, (size_t)x, (size_t)y)[0] : 0;
		if (gd >= 1)
			continue;
		rnd_lobe_classify(&cx, (size_t)x, (size_t)y, full, t->lob[t->nt], t->have[t->nt]);
		t->bw[t->nt] = bw;
		t->gd[t->nt++] = gd;
	}
}

/*
 * View vi's taps from the cache; computed into it (or *local when it is
 * full) on first use, and again with the directions when `full` asks for
 * them of a set that has only the amplitudes.
 */
static struct rnd_tap_set *cached_taps(const struct rnd_blend_frame *f, int monitor, struct vec3 p,
				       struct vec3 n, size_t vi, const double pxy[2], bool full,
				       struct rnd_tap_cache *tc, struct rnd_tap_set *local)
{
	for (int i = 0; i < tc->n; i++)
		if (tc->set[i].view == vi) {
			if (full && !tc->set[i].full)
				view_taps(f, monitor, p, n, vi, pxy, true, &tc->set[i]);
			return &tc->set[i];
		}
	struct rnd_tap_set *t = tc->n < 2 * ULR_MAX_K ? &tc->set[tc->n++] : local;
	view_taps(f, monitor, p, n, vi, pxy, full, t);
	return t;
}

/* Each lobe's frame of a full set, once however many blends read it. */
static void set_quats(struct rnd_tap_set *t)
{
	if (t->quats)
		return;
	for (int k = 0; k < t->nt; k++)
		for (int slot = 0; slot < RND_CLASS_SLOTS; slot++)
			if (t->have[k][slot])
				t->q[k][slot] = rnd_lobe_frame_quat(t->lob[k][slot].c, t->lob[k][slot].major);
	t->quats = true;
}

/*
 * rnd_opts.carry_transmissive: whether a blended transmissive lobe of
 * direction c is turned by the least rotation that takes a (the views' rays
 * to p, averaged as its direction was) to b (the eye's ray): the views
 * interpolate the directions they span (direction_weights), and what is left
 * of the eye's ray is carried as through a window, which a bundle is when it
 * follows its ray: its deviation from a along the turn is less than the turn
 * itself. A bundle bent further than that in the plane of the turn (thick
 * glass, an internal reflection: the beer's base, whose exit elevation flips
 * between views) keeps its measured direction. The scale is the turn: no
 * constant. A bundle that passes is turned by its gain along the turn
 * (turn_gain: a window's whole turn, a lens's part of it) and keeps the light
 * of its monitors only as far as it stays on them (slot_light). The
 * imputation of a view's missing matte (rnd_blend_term) blends and turns as
 * the eye's blend does (slot_light), so that a view with an empty matte and
 * one without a matte render alike (test_render_bottom/test_bottom_blend:
 * 0.252 against 0.276 when only the eye's blend turned). Turned as a window
 * the imputation had cost the glass sphere up to 1.6 dB at captured views
 * (cameras 4 and 5 sweep the bottom monitor, 45 deg above camera 0: its
 * lens-like lobes were carried the whole way).
 */
static bool window_turn(struct vec3 c, struct vec3 a, struct vec3 b)
{
	struct vec3 t = v3_sub(b, v3_scale(a, v3_dot(a, b)));
	double tl = v3_len(t);
	if (!(tl > 1e-12))
		return false;
	/*
	 * |atan2(y, x)| < atan2(tl, ab), both angles in [0, pi], compared by
	 * their cosines (cos falls on [0, pi]): x / |(x, y)| > ab / |(tl, ab)|,
	 * without the two atan2 (0.9 % of a frame's instructions, callgrind of
 * bench_frame on the beer demo scan). c in neither direction: 0.
	 */
	double y = v3_dot(c, t) / tl, x = v3_dot(c, a), ab = v3_dot(a, b);
	double r1 = sqrt(x * x + y * y), r2 = sqrt(tl * tl + ab * ab);
	return r1 > 0 ? x * r2 > ab * r1 : true;
}

/*
 * The map's light through the blended lobe: centre c (a weighted sum of the
 * taps' centres), its frame the weighted mean of the taps' frames q (its
 * major axis made normal to c), widths s_major, s_minor; turned from
 * turn[0] to turn[1] when turn is not NULL (window_turn); into e.
 */
static void blended_gauss(const struct rnd_blend_frame *f, struct vec3 c, const struct quat *q,
			  const double *qw, int nq, double s_major, double s_minor, const struct vec3 *turn,
			  double e[3])
{
	c = v3_norm(c);
	struct quat qm = nq == 1 ? q[0] : q_weighted_mean(q, qw, nq);
	struct mat3 fm = q_to_m3(qm);
	struct vec3 mj = v3(fm.m[0][0], fm.m[1][0], fm.m[2][0]);
	if (turn) {
		c = v3_norm(rnd_turn(turn[0], turn[1], c));
		mj = rnd_turn(turn[0], turn[1], mj);
	}
	mj = v3_sub(mj, v3_scale(c, v3_dot(mj, c)));
	if (v3_len(mj) < 1e-9) {
		struct vec3 b2;
		v3_basis(c, &mj, &b2);
	}
	struct env_lobe g = { .centre = m3_apply(&f->to_lab, c),
			      .major = m3_apply(&f->to_lab, v3_norm(mj)),
			      .sigma_major = s_major,
			      .sigma_minor = s_minor };
	env_gauss(f->env, &g, e);
}

/*
 * The amplitudes of view v's lobes on `monitor` at its image point (px, py),
 * every valid lobe of both classes, bilinear over the 4 pixels around it, per
 * channel: the fraction of that monitor's light its mattes say reach the
 * pixel (premultiplied by alpha, render.h).
 */
void rnd_blend_lobe_amp(const struct rnd_view *v, int monitor, double px, double py, double amp[3])
{
	const struct vt_image *em = view_em(v, monitor);
	const struct rnd_lobe_table *t = &v->lobes[monitor];
	amp[0] = amp[1] = amp[2] = 0;
	if (!em->data || !t->first || t->src != em->data || t->w != em->width || t->h != em->height)
		return;
	double fx = px - 0.5, fy = py - 0.5;
	long x0 = (long)floor(fx), y0 = (long)floor(fy);
	double ax = fx - (double)x0, ay = fy - (double)y0;
	for (int k = 0; k < 4; k++) {
		double bw = ((k & 1) ? ax : 1 - ax) * ((k & 2) ? ay : 1 - ay);
		long x = x0 + (k & 1), y = y0 + ((k >> 1) & 1);
		x = x < 0 ? 0 : x >= (long)t->w ? (long)t->w - 1 : x;
		y = y < 0 ? 0 : y >= (long)t->h ? (long)t->h - 1 : y;
		size_t i = (size_t)y * t->w + (size_t)x;
		for (uint32_t l = t->first[i]; l < t->first[i + 1]; l++)
			for (int c = 0; c < 3; c++)
				amp[c] += bw * t->lobe[l].a[c];
	}
}


/*
 * The amplitudes per lobe class (0 reflective, 1 transmissive) and channel
 * of `monitor`'s lobes over views vi with weights w at their image points
 * pxy: per view the 4 pixels around its point, bilinear, as rnd_blend_term
 * classifies them from p, unscaled by g (what the sweeps measured). Views
 * without that monitor's matte add 0. tc is `monitor`'s tap cache, shared
 * with rnd_blend_term (a view's taps of one monitor at p are the same whichever
 * list asks).
 */
void rnd_blend_class_amp(const struct rnd_blend_frame *f, int monitor, struct vec3 p, struct vec3 n,
			    const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
			    struct rnd_tap_cache *tc, double amp[2][3])
{
	memset(amp, 0, 2 * sizeof(amp[0]));
	for (size_t j = 0; j < nv; j++) {
		struct rnd_tap_set local;
		if (!view_em(&f->m->view[vi[j]], monitor)->data)
			continue;
		const struct rnd_tap_set *t = cached_taps(f, monitor, p, n, vi[j], pxy[j], false, tc, &local);
		for (int k = 0; k < t->nt; k++)
			for (int slot = 0; slot < RND_CLASS_SLOTS; slot++)
				for (int c = 0; t->have[k][slot] && c < 3; c++)
					amp[slot & 1][c] += w[j] * t->bw[k] * t->lob[k][slot].a[c];
	}
}
/*
 * Slots of rnd_blend_joint: each monitor's lobes as rnd_blend_term has them,
 * slot 2 mo + r reflective, JOINT_T + 2 mo + r transmissive (r 0 the
 * pixel's stronger lobe of the class on that monitor, 1 the weaker).
 */
#define JOINT_T 4
#define JOINT_SLOTS (JOINT_T + 2 * EM_MAX_LOBES)
#define MAXJ (MAX_TAPS * 2 * RND_CLASS_SLOTS)

/* The joint slot of a tap set's slot (lobe_table.h's classes) on monitor mo. */
static int joint_slot(int slot, int mo)
{
	return ((slot & 1) ? JOINT_T : 0) + 2 * mo + (slot >> 1);
}

struct joint_tap {
	const struct rlobe *l;
	const struct quat *q;   /* its frame (rnd_lobe_frame_quat) */
	double tw;
	double lw;              /* tw without the view's weight: the pixels' bilinear weight times 1 - g */
	int mo, slot;
	size_t view;            /* index into the blend's views */
};

/*
 * What slot_light needs of the point and the blend's views that does not
 * depend on the slot, computed once per blend (blend_point_init): each
 * view's ray to p, the eye's ray and the views' rays in its tangent planes
 * (direction_weights, turn_gain). The same expressions as were written out
 * per slot, so the same numbers.
 */
struct blend_point {
	struct vec3 p;
	const size_t *vi;
	size_t nv;
	struct vec3 a[ULR_MAX_K];       /* view j's ray to p, unit */
	struct vec3 b, b1, b2;          /* the eye's ray to p, unit, and v3_basis of it */
	double ub[ULR_MAX_K][2];        /* a[j] in b's tangent plane (turn_gain) */
	double ue[ULR_MAX_K][2];        /* the unit direction from p to view j in the tangent
					 * plane of the direction to the eye (direction_weights) */
};

static void blend_point_init(const struct rnd_blend_frame *f, struct vec3 p, const size_t *vi, size_t nv,
			     struct blend_point *bp)
{
	struct vec3 ve = v3_norm(v3_sub(f->eye, p)), e1, e2;
	v3_basis(ve, &e1, &e2);
	bp->p = p;
	bp->vi = vi;
	bp->nv = nv;
	bp->b = v3_norm(v3_sub(p, f->eye));
	v3_basis(bp->b, &bp->b1, &bp->b2);
	for (size_t j = 0; j < nv; j++) {
		struct vec3 c = f->m->view[vi[j]].cam.center, vj = v3_norm(v3_sub(c, p));
		bp->a[j] = v3_norm(v3_sub(p, c));
		bp->ub[j][0] = v3_dot(bp->a[j], bp->b1);
		bp->ub[j][1] = v3_dot(bp->a[j], bp->b2);
		bp->ue[j][0] = v3_dot(vj, e1);
		bp->ue[j][1] = v3_dot(vj, e2);
	}
}

/*
 * Weights lam of views vi (prior weights w, the light each view brings to
 * this lobe) for the direction of a transmissive lobe, with linear
 * precision: the views' rays to p (in the tangent plane of the eye's ray at
 * p) averaged with lam give the eye's ray, so an exit direction that changes
 * linearly with the view (an upright cylinder's exit elevation is minus the
 * eye's) comes out right between views, where ULR's weights (sharp, for
 * epipole consistency: 0.78 on camera 0 at an eye 15 deg above it and 25 deg
 * below camera 4) leave it near the nearest view's. lam_j = w_j (1 + b.(u_j
 * - u_w)), the least change of w (in the w-weighted sense) that meets the
 * constraint, with b = (C + r I)^-1 (u_e - u_w), C the views' w-weighted
 * covariance and r = DIR_RIDGE rad^2: a direction the views span with less
 * than that moves the weights little (a view that brings little light says
 * little about the bundle's direction); then scaled down so that no lam_j <
 * 0 (no extrapolation past the views). One view: lam = w.
 */
#define DIR_RIDGE 0.01
static void direction_weights(const struct blend_point *bp, const double *w, double *lam)
{
	const double(*u)[2] = bp->ue;
	size_t nv = bp->nv;
	double uw[2] = { 0, 0 }, ws = 0;
	for (size_t j = 0; j < nv; j++) {
		uw[0] += w[j] * u[j][0];
		uw[1] += w[j] * u[j][1];
		ws += w[j];
		lam[j] = w[j];
	}
	if (nv < 2 || !(ws > 0))
		return;
	uw[0] /= ws;
	uw[1] /= ws;
	double c00 = DIR_RIDGE, c01 = 0, c11 = DIR_RIDGE;
	for (size_t j = 0; j < nv; j++) {
		double dx = u[j][0] - uw[0], dy = u[j][1] - uw[1];
		c00 += w[j] / ws * dx * dx;
		c01 += w[j] / ws * dx * dy;
		c11 += w[j] / ws * dy * dy;
	}
	double det = c00 * c11 - c01 * c01, gx = -uw[0], gy = -uw[1];
	double bx = (c11 * gx - c01 * gy) / det, by = (c00 * gy - c01 * gx) / det, s = 1;
	for (size_t j = 0; j < nv; j++) {
		double t = bx * (u[j][0] - uw[0]) + by * (u[j][1] - uw[1]);
		if (t < -1)
			s = fmin(s, -1 / t);
	}
	for (size_t j = 0; j < nv; j++)
		lam[j] = w[j] * (1 + s * (bx * (u[j][0] - uw[0]) + by * (u[j][1] - uw[1])));
}

/*
 * Whether one bundle: the views that hold transmissive rank r on the back
 * monitor and those that hold it on the bottom one are mostly not the same
 * (sum over views of the lesser of a view's two amplitudes under half of the
 * lesser total). A view with lobes on both sees two bundles; views that
 * each see the bundle on one monitor see one bundle that crosses between
 * them as the view moves.
 */
static bool one_bundle(const struct joint_tap *jt, size_t nj, int r, size_t nv)
{
	double ab[ULR_MAX_K] = { 0 }, at[ULR_MAX_K] = { 0 }, sb = 0, st = 0, both = 0;
	for (size_t j = 0; j < nj; j++) {
		double l = jt[j].tw * (jt[j].l->a[0] + jt[j].l->a[1] + jt[j].l->a[2]);
		if (jt[j].slot == JOINT_T + r)
			ab[jt[j].view] += l, sb += l;
		else if (jt[j].slot == JOINT_T + 2 + r)
			at[jt[j].view] += l, st += l;
	}
	for (size_t j = 0; j < nv; j++)
		both += fmin(ab[j], at[j]);
	return sb > 0 && st > 0 && both < 0.5 * fmin(sb, st);
}

/*
 * How far a bundle's direction moves along the turn from a (the views' ray)
 * to b (the eye's) per unit of the ray, from the views that hold it: a window
 * 1, a ball lens near its axis a third (n = 1.5: the exit direction turns by
 * 1 - 2 (1 - 1/n) of the entry's), a bundle that keeps or reverses its
 * direction 0 or less. Its directions (cv[j] view j's sum of lobe centres,
 * vw[j] its weight) are fitted to the views' rays as c = c0 + G (a - a0) in
 * the tangent planes of b and of c (b's frame carried to c by the least
 * rotation, so that a window's G is I), with the ridge DIR_RIDGE towards an
 * isotropic gain that is itself fitted (the traces) with the ridge towards a
 * window's 1: a direction the views do not span takes the gain of those they
 * span (cameras 4 and 5 are 9 deg apart in elevation, the positions 30 deg in
 * azimuth), and views that span none, or a single view, a window's. G's gain
 * along the turn, in [0, 1] (no further than a window).
 */
static double turn_gain(const struct blend_point *bp, const double *vw, const struct vec3 *cv, struct vec3 c,
			struct vec3 a)
{
	struct vec3 b = bp->b, b1 = bp->b1, b2 = bp->b2;
	const double(*u)[2] = bp->ub;
	size_t nv = bp->nv;
	if (!(v3_dot(b, c) > 0))
		return 1;
	struct vec3 e1 = rnd_turn(b, c, b1), e2 = rnd_turn(b, c, b2);
	double g[ULR_MAX_K][2], wj[ULR_MAX_K], ws = 0, mu[2] = { 0, 0 }, mg[2] = { 0, 0 };
	for (size_t j = 0; j < nv; j++) {
		wj[j] = vw[j] > 0 && v3_len(cv[j]) > 0 ? vw[j] : 0;
		if (!(wj[j] > 0))
			continue;
		struct vec3 cj = v3_norm(cv[j]);
		g[j][0] = v3_dot(cj, e1);
		g[j][1] = v3_dot(cj, e2);
		ws += wj[j];
		for (int i = 0; i < 2; i++) {
			mu[i] += wj[j] * u[j][i];
			mg[i] += wj[j] * g[j][i];
		}
	}
	if (!(ws > 0))
		return 1;
	double saa[2][2] = { { 0 } }, sca[2][2] = { { 0 } };
	for (int i = 0; i < 2; i++) {
		mu[i] /= ws;
		mg[i] /= ws;
	}
	for (size_t j = 0; j < nv; j++)
		for (int r = 0; wj[j] > 0 && r < 2; r++)
			for (int s = 0; s < 2; s++) {
				saa[r][s] += wj[j] / ws * (u[j][r] - mu[r]) * (u[j][s] - mu[s]);
				sca[r][s] += wj[j] / ws * (g[j][r] - mg[r]) * (u[j][s] - mu[s]);
			}
	double ta = saa[0][0] + saa[1][1], giso = ta > 1e-12 ? (sca[0][0] + sca[1][1]) / ta : 1;
	for (int i = 0; i < 2; i++) {
		saa[i][i] += DIR_RIDGE;
		sca[i][i] += DIR_RIDGE * giso;
	}
	/* G d = sca saa^-1 d, d the turn in b's tangent plane */
	double d[2] = { -v3_dot(a, b1), -v3_dot(a, b2) }, dd = d[0] * d[0] + d[1] * d[1];
	if (!(dd > 1e-24))
		return 1;
	double det = saa[0][0] * saa[1][1] - saa[0][1] * saa[1][0];
	double x0 = (saa[1][1] * d[0] - saa[0][1] * d[1]) / det, x1 = (saa[0][0] * d[1] - saa[1][0] * d[0]) / det;
	double gd0 = sca[0][0] * x0 + sca[0][1] * x1, gd1 = sca[1][0] * x0 + sca[1][1] * x1;
	double s = (d[0] * gd0 + d[1] * gd1) / dd;
	return s > 1 ? 1 : s > 0 ? s : 0;
}

/* The direction a fraction s of the way from a to b along their great circle (unit a, b). */
static struct vec3 slerp_to(struct vec3 a, struct vec3 b, double s)
{
	double th = atan2(v3_len(v3_cross(a, b)), v3_dot(a, b));
	if (s >= 1 || !(sin(th) > 1e-12))
		return b;
	return v3_norm(v3_add(v3_scale(a, sin((1 - s) * th)), v3_scale(b, sin(s * th))));
}

/*
 * The part of a lobe (centre c from p, widths s_major, s_minor radians) that
 * lies on the monitor of frame fr: the mass on the monitor (lobe_table.h
 * rnd_lobe_mass_round) of the lobe where its centre's ray meets the
 * monitor's plane, its widths at that distance (isotropic, the larger). 0
 * when the ray meets no plane ahead, or the rig has no such monitor.
 */
static double mass_on_monitor(const struct mon_frame *fr, struct vec3 p, struct vec3 c, double s_major)
{
	if (!(fr->w_px > 0) || !(fr->pitch > 0))
		return 0;
	struct vec3 nm = v3_cross(fr->u, fr->v);
	double den = v3_dot(c, nm), t = den != 0 ? v3_dot(v3_sub(fr->o, p), nm) / den : -1;
	if (!(t > 0))
		return 0;
	struct vec3 q = v3_sub(v3_madd(p, c, t), fr->o);
	double sg = vt_max_lo(s_major * t / fr->pitch, 1e-3);
	return rnd_lobe_mass_round(fr, v3_dot(q, fr->u) / fr->pitch, v3_dot(q, fr->v) / fr->pitch, sg);
}

/*
 * The light of one slot's blended lobe: the taps jt of that slot (over views
 * vi), its amplitude into a (am: the part each monitor's lobes brought), the
 * map's light through it into ev; false when it holds none. dirs: its
 * direction with linear precision over its views (direction_weights); carry:
 * then turned on to the eye's ray where it is seen through a window
 * (window_turn), by the bundle's gain along the turn (turn_gain).
 */
static bool slot_light(const struct rnd_blend_frame *f, const struct blend_point *bp, const struct joint_tap *jt,
		       size_t nj, int slot, bool dirs, bool carry, double a[3], double am[2][3], double ev[3])
{
	struct vec3 p = bp->p;
	size_t nv = bp->nv;
	double wsum = 0, smaj = 0, smin = 0;
	struct vec3 c = v3(0, 0, 0);
	struct quat q[MAXJ];
	double qw[MAXJ];
	int nq = 0;
	memset(a, 0, 3 * sizeof(a[0]));
	memset(am, 0, 2 * sizeof(am[0]));
	double vw[ULR_MAX_K] = { 0 }, fac[ULR_MAX_K];
	struct vec3 turn[2] = { v3(0, 0, 0), v3(0, 0, 0) }, cv[ULR_MAX_K];
	for (size_t j = 0; j < nv; j++) {
		fac[j] = 1;
		cv[j] = v3(0, 0, 0);
	}
	if (dirs) {
		for (size_t j = 0; j < nj; j++)
			if (jt[j].slot == slot)
				vw[jt[j].view] += jt[j].tw * vt_max_lo(jt[j].l->a[0] + jt[j].l->a[1] + jt[j].l->a[2], 1e-12);
		double lam[ULR_MAX_K];
		direction_weights(bp, vw, lam);
		for (size_t j = 0; j < nv; j++)
			fac[j] = vw[j] > 0 ? lam[j] / vw[j] : 0;
		double fs = 0, n0 = 0;
		for (size_t j = 0; j < nv; j++)
			fs += fac[j] * vw[j], n0 += vw[j];
		for (size_t j = 0; j < nv && fs > 0; j++)
			fac[j] *= n0 / fs;
	}
	for (size_t j = 0; j < nj; j++) {
		if (jt[j].slot != slot)
			continue;
		const struct rlobe *l = jt[j].l;
		double tw = jt[j].tw, lum = l->a[0] + l->a[1] + l->a[2];
		for (int k = 0; k < 3; k++) {
			a[k] += tw * l->a[k];
			am[jt[j].mo][k] += tw * l->a[k];
		}
		c = v3_madd(c, l->c, fac[jt[j].view] * tw * vt_max_lo(lum, 1e-12));
		if (carry) {
			turn[0] = v3_madd(turn[0], bp->a[jt[j].view], fac[jt[j].view] * tw * vt_max_lo(lum, 1e-12));
			cv[jt[j].view] = v3_madd(cv[jt[j].view], l->c, jt[j].lw * vt_max_lo(lum, 1e-12));
		}
		smaj += tw * l->s_major;
		smin += tw * l->s_minor;
		wsum += tw;
		q[nq] = *jt[j].q;
		qw[nq++] = tw;
	}
	if (wsum <= 0 || a[0] + a[1] + a[2] <= 0)
		return false;
	if (carry) {
		turn[0] = v3_norm(turn[0]);
		turn[1] = bp->b;
		carry = window_turn(v3_norm(c), turn[0], turn[1]);
		double lv[ULR_MAX_K];
		for (size_t j = 0; j < nv; j++)
			lv[j] = v3_len(cv[j]);
		double s = carry ? turn_gain(bp, lv, cv, v3_norm(c), turn[0]) : 0;
		carry = s > 0;
		if (carry)
			turn[1] = slerp_to(turn[0], turn[1], s);
	}
	blended_gauss(f, c, q, qw, nq, smaj / wsum, smin / wsum, carry ? turn : NULL, ev);
	if (carry) {
		/*
		 * A carried lobe keeps the light of its monitors (those its taps
		 * came from) only as far as it stays on them where the eye is: C''
		 * is the monitors' light, the other directions C's (relight.h). As a
		 * ratio to the lobe before the turn (a blend of other turntable
		 * angles need not lie on the eye's back monitor either), at most 1.
		 */
		struct vec3 cn = v3_norm(c), ct = v3_norm(rnd_turn(turn[0], turn[1], cn));
		double before = 0, after = 0;
		for (int mo = 0; mo < 2; mo++)
			if (am[mo][0] + am[mo][1] + am[mo][2] > 0) {
				before += mass_on_monitor(&f->mon[mo], p, cn, smaj / wsum);
				after += mass_on_monitor(&f->mon[mo], p, ct, smaj / wsum);
			}
		double k = before > 0 ? vt_min_hi(after / before, 1) : 1;
		for (int ch = 0; ch < 3; ch++)
			ev[ch] *= k;
	}
	return true;
}

/*
 * rnd_blend_term: each slot blended as rnd_blend_joint blends it on one
 * monitor (slot_light); with carry_transmissive the transmissive ones with
 * linear precision and turned, as the eye's blend does, so that a view whose
 * matte of this monitor is imputed gets what the eye's blend over the same
 * views would give (a view with an empty matte renders as one without).
 */
void rnd_blend_term(const struct rnd_blend_frame *f, int monitor, struct vec3 p, struct vec3 n,
		     const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
		     struct rnd_tap_cache *tc, double rgb[3], double cls_rgb[2][3], double cls_amp[2][3])
{
	struct rnd_tap_set local[ULR_MAX_K];
	struct joint_tap jt[MAXJ];
	size_t nj = 0;

	rgb[0] = rgb[1] = rgb[2] = 0;
	for (int cls = 0; cls < 2; cls++)
		for (int k = 0; k < 3; k++) {
			if (cls_rgb)
				cls_rgb[cls][k] = 0;
			if (cls_amp)
				cls_amp[cls][k] = 0;
		}
	for (size_t j = 0; j < nv && j < ULR_MAX_K; j++) {
		struct rnd_tap_set *t = cached_taps(f, monitor, p, n, vi[j], pxy[j], true, tc, &local[j]);
		set_quats(t);
		for (int k = 0; k < t->nt; k++) {
			double tw = w[j] * t->bw[k] * (1 - t->gd[k]);
			for (int slot = 0; slot < RND_CLASS_SLOTS; slot++)
				if (t->have[k][slot])
					jt[nj++] = (struct joint_tap){ &t->lob[k][slot], &t->q[k][slot], tw,
								       t->bw[k] * (1 - t->gd[k]), monitor,
								       joint_slot(slot, monitor), j };
		}
	}
	/* slot by slot: each class's stronger lobes blended into one, its weaker ones into another */
	struct blend_point bp;
	blend_point_init(f, p, vi, nv < ULR_MAX_K ? nv : ULR_MAX_K, &bp);
	unsigned used = 0; /* as in rnd_blend_joint: an empty slot adds nothing */
	for (size_t j = 0; j < nj; j++)
		used |= 1u << jt[j].slot;
	for (int slot = 0; slot < RND_CLASS_SLOTS; slot++) {
		int cls = slot & 1;
		bool dirs = cls && f->carry_transmissive;
		double a[3], am[2][3], e[3];
		if (!((used >> joint_slot(slot, monitor)) & 1) ||
		    !slot_light(f, &bp, jt, nj, joint_slot(slot, monitor), dirs, dirs, a, am, e))
			continue;
		for (int k = 0; k < 3; k++) {
			rgb[k] += a[k] * e[k];
			if (cls_rgb)
				cls_rgb[cls][k] += a[k] * e[k];
			if (cls_amp)
				cls_amp[cls][k] += a[k];
		}
	}
}

void rnd_blend_joint(const struct rnd_blend_frame *f, unsigned mons, struct vec3 p, struct vec3 n,
		     const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
		     struct rnd_tap_cache tc[2], bool per_monitor, double e[2][3])
{
	struct joint_tap jt[MAXJ];
	size_t nj = 0;

	/* where a view's taps go when the cache is full: jt points into them until
	 * the end, so they live as long as jt (not one loop turn) */
	struct rnd_tap_set local[ULR_MAX_K][2];

	memset(e, 0, 2 * sizeof(e[0]));
	for (size_t j = 0; j < nv && j < ULR_MAX_K; j++) {
		struct rnd_tap_set *t[2] = { NULL, NULL };
		for (int mo = 0; mo < 2; mo++)
			if ((mons & (1u << mo)) && view_em(&f->m->view[vi[j]], mo)->data) {
				t[mo] = cached_taps(f, mo, p, n, vi[j], pxy[j], true, &tc[mo], &local[j][mo]);
				set_quats(t[mo]);
			}
		for (int mo = 0; mo < 2; mo++)
			for (int k = 0; t[mo] && k < t[mo]->nt; k++) {
				double tw = w[j] * t[mo]->bw[k] * (1 - t[mo]->gd[k]);
				for (int slot = 0; slot < RND_CLASS_SLOTS; slot++)
					if (t[mo]->have[k][slot])
						jt[nj++] = (struct joint_tap){ &t[mo]->lob[k][slot], &t[mo]->q[k][slot], tw,
									       t[mo]->bw[k] * (1 - t[mo]->gd[k]), mo,
									       joint_slot(slot, mo), j };
			}
	}
	/* one bundle seen on the back monitor by some views and on the bottom one by others: one lobe */
	for (int r = 0; r < 2 && !per_monitor; r++)
		if (one_bundle(jt, nj, r, nv))
			for (size_t j = 0; j < nj; j++)
				if (jt[j].slot == JOINT_T + 2 + r)
					jt[j].slot = JOINT_T + r;
	/* the slots that hold a tap: an empty one adds nothing (its direction weights are not needed) */
	unsigned used = 0;
	for (size_t j = 0; j < nj; j++)
		used |= 1u << jt[j].slot;
	struct blend_point bp;
	blend_point_init(f, p, vi, nv < ULR_MAX_K ? nv : ULR_MAX_K, &bp);
	for (int slot = 0; slot < JOINT_SLOTS; slot++) {
		if (!((used >> slot) & 1))
			continue;
		bool dirs = slot >= JOINT_T && !per_monitor;
		double a[3], am[2][3], ev[3];
		if (!slot_light(f, &bp, jt, nj, slot, dirs, dirs && f->carry_transmissive, a, am, ev))
			continue;
		/* each monitor's term gets the part of the lobe's light its lobes brought */
		for (int mo = 0; mo < 2; mo++)
			for (int k = 0; k < 3; k++)
				e[mo][k] += am[mo][k] * ev[k];
	}
}
