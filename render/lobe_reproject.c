#include "render/lobe_reproject.h"

#include <math.h>

#include "render/lobe_table.h"

/*
 * A lobe seen from P: centre direction c and the directions d1, d2 to its
 * major and minor 1-sigma points give its opening angles and major axis.
 */
static void lobe_angles(struct vec3 c, struct vec3 d1, struct vec3 d2, struct rlobe *r)
{
	r->c = c;
	r->s_major = v3_unit_angle(c, d1);
	r->s_minor = v3_unit_angle(c, d2);
	struct vec3 mj = v3_sub(d1, v3_scale(c, v3_dot(d1, c)));
	double lm = v3_len(mj);
	if (lm < 1e-12) {
		v3_basis(c, &mj, &d2);
		lm = v3_len(mj);
	}
	mj = lm > 0 ? v3_scale(mj, 1.0 / lm) : mj; /* v3_norm, its length taken once */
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

/* reproject() from a table lobe: the same geometry, already on the monitor in 3D (c: the unit direction to m0) */
static void reproject_table(const struct rnd_lobe *l, struct vec3 p, struct vec3 c, struct rlobe *r)
{
	struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]);
	struct vec3 d1 = v3_norm(v3_sub(v3_add(m0, v3(l->e1[0], l->e1[1], l->e1[2])), p));
	struct vec3 d2 = v3_norm(v3_sub(v3_add(m0, v3(l->e2[0], l->e2[1], l->e2[2])), p));
	for (int k = 0; k < 3; k++)
		r->a[k] = l->a[k];
	lobe_angles(c, d1, d2, r);
}

struct quat rnd_lobe_frame_quat(struct vec3 c, struct vec3 mj)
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

static void carry_init(struct rnd_carry *k, const struct mon_frame *f, struct vec3 n, struct vec3 vj,
		       struct vec3 ve)
{
	k->a = v3_reflect(vj, n);
	k->b = v3_reflect(ve, n);
	k->cab = v3_dot(k->a, k->b);
	k->same = k->cab >= 1 - 1e-15;
	k->w = v3_cross(k->a, k->b);
	k->nm = v3_cross(f->u, f->v);
}

/* x turned by the least rotation that takes unit a to unit b (x itself when they are opposite). */
static struct vec3 carry_rotate(const struct rnd_carry *k, struct vec3 x)
{
	if (k->cab <= -1 + 1e-9)
		return x;
	return v3_add(v3_add(v3_scale(x, k->cab), v3_cross(k->w, x)), v3_scale(k->w, v3_dot(k->w, x) / (1 + k->cab)));
}

/*
 * A reflective lobe's centre c carried to the eye's mirror ray, into *cc;
 * false when it no longer falls on the monitor (within the margin
 * rnd_lobe_ok allows), seen from p. The centre alone decides, so a lobe that
 * fails is dropped before its widths are reprojected.
 */
static bool carry_centre(const struct rnd_carry *k, const struct mon_frame *f, struct vec3 p, struct vec3 c,
			 struct vec3 *cc)
{
	*cc = v3_norm(carry_rotate(k, c));
	double den = v3_dot(*cc, k->nm);
	if (fabs(den) < 1e-12)
		return false;
	double t = v3_dot(v3_sub(f->o, p), k->nm) / den;
	if (!(t > 0))
		return false;
	struct vec3 q = v3_sub(v3_madd(p, *cc, t), f->o);
	double u = v3_dot(q, f->u) / f->pitch, w = v3_dot(q, f->v) / f->pitch;
	return u >= -0.25 * f->w_px && u <= 1.25 * f->w_px && w >= -0.25 * f->h_px &&
	       w <= 1.25 * f->h_px;
}

/* The lobe's major axis carried with its centre (now cc), kept perpendicular to it and signed. */
static void carry_major(const struct rnd_carry *k, struct vec3 cc, struct rlobe *r)
{
	r->c = cc;
	struct vec3 mj = carry_rotate(k, r->major);
	mj = v3_sub(mj, v3_scale(r->c, v3_dot(mj, r->c)));
	double lm = v3_len(mj);
	if (lm < 1e-12) {
		struct vec3 b2;
		v3_basis(r->c, &mj, &b2);
		lm = v3_len(mj);
	}
	mj = lm > 0 ? v3_scale(mj, 1.0 / lm) : mj; /* v3_norm, its length taken once */
	struct vec3 ref = fabs(r->c.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0);
	r->major = v3_dot(mj, ref) < 0 ? v3_neg(mj) : mj;
}

/*
 * A reflective lobe measured along view ray vj carried to the eye's ray ve
 * (render.h): turned with the mirror ray. False when the carried centre no
 * longer falls on the monitor (within the margin rnd_lobe_ok allows), seen from p.
 */
static bool carry_reflected(const struct mon_frame *f, struct vec3 p, struct vec3 n, struct vec3 vj,
			    struct vec3 ve, struct rlobe *r)
{
	struct rnd_carry k;
	struct vec3 cc;
	carry_init(&k, f, n, vj, ve);
	if (k.same)
		return true; /* the eye is on the view's ray: the lobe as measured */
	bool on = carry_centre(&k, f, p, r->c, &cc);
	carry_major(&k, cc, r);
	return on;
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
 * transmissive, out[2], out[3] the weaker of two lobes of one class (both
 * are measured light: keeping the stronger alone lost a fifth of a two-lobe
 * pixel's light).
 */
static void put_lobe(const struct rlobe *r, int cls, struct rlobe out[RND_CLASS_SLOTS], bool have[RND_CLASS_SLOTS])
{
	if (!have[cls]) {
		out[cls] = *r;
		have[cls] = true;
		return;
	}
	double sum = r->a[0] + r->a[1] + r->a[2];
	if (out[cls].a[0] + out[cls].a[1] + out[cls].a[2] >= sum) {
		out[2 + cls] = *r;
	} else {
		out[2 + cls] = out[cls];
		out[cls] = *r;
	}
	have[2 + cls] = true;
}

void rnd_classify_begin(const struct rnd_view *v, int monitor, struct vec3 p, struct vec3 n, struct vec3 vj,
			struct vec3 ve, struct rnd_classify_ctx *c)
{
	const struct vt_image *em = view_em(v, monitor);
	const struct rnd_lobe_table *t = &v->lobes[monitor];
	c->v = v;
	c->monitor = monitor;
	view_frame(v, monitor, &c->fr);
	c->t = t->first && t->src == em->data && t->w == em->width && t->h == em->height ? t : NULL;
	c->p = p;
	c->n = n;
	c->vj = vj;
	c->ve = ve;
	c->k_set = false;
}

struct vec3 rnd_turn(struct vec3 a, struct vec3 b, struct vec3 x)
{
	struct rnd_carry k = { .a = a, .b = b, .cab = v3_dot(a, b), .w = v3_cross(a, b) };
	return k.cab >= 1 - 1e-15 ? x : carry_rotate(&k, x);
}

void rnd_lobe_classify(struct rnd_classify_ctx *c, size_t x, size_t y, bool full,
		       struct rlobe out[RND_CLASS_SLOTS], bool have[RND_CLASS_SLOTS])
{
	const struct rnd_lobe_table *t = c->t;
	struct vec3 p = c->p, n = c->n;
	struct em_fit f;
	int count;
	size_t i0 = 0;
	if (t) {
		i0 = t->first[y * t->w + x];
		count = (int)(t->first[y * t->w + x + 1] - i0);
	} else {
		em_unpack(img_px(view_em(c->v, c->monitor), x, y), &f);
		count = f.count;
	}
	for (int k = 0; k < RND_CLASS_SLOTS; k++)
		have[k] = false;
	for (int i = 0; i < count; i++) {
		struct rlobe r;
		if (t) {
			/* a reflective lobe whose carried centre leaves the monitor is not reprojected */
			const struct rnd_lobe *tl = &t->lobe[i0 + (size_t)i];
			struct vec3 d = v3_norm(v3_sub(v3(tl->m0[0], tl->m0[1], tl->m0[2]), p)), cc;
			int cls = v3_dot(d, n) >= 0 ? 0 : 1;
			if (cls == 0 && !c->k_set) {
				carry_init(&c->k, &c->fr, n, c->vj, c->ve);
				c->k_set = true;
			}
			bool carried = cls == 0 && !c->k.same;
			if (carried && !carry_centre(&c->k, &c->fr, p, d, &cc))
				continue; /* its light is C''s now */
			if (full) {
				if (cls == 1 && !isnan(tl->q[0])) {
					/* seen from where its light leaves the hull (render/lobe_exit.h) */
					struct vec3 q = v3(tl->q[0], tl->q[1], tl->q[2]);
					reproject_table(tl, q, v3_norm(v3_sub(v3(tl->m0[0], tl->m0[1], tl->m0[2]), q)), &r);
				} else {
					reproject_table(tl, p, d, &r);
				}
				if (carried)
					carry_major(&c->k, cc, &r);
			} else {
				for (int q = 0; q < 3; q++)
					r.a[q] = tl->a[q];
			}
			put_lobe(&r, cls, out, have);
			continue;
		}
		if (!rnd_lobe_ok(&c->fr, &f.lobe[i]) || !rnd_lobe_on_monitor(&c->fr, &f.lobe[i]))
			continue;
		reproject(&c->fr, &f.lobe[i], p, &r);
		int cls = v3_dot(r.c, n) >= 0 ? 0 : 1; /* phi <= 90 deg: reflective */
		if (cls == 0 && !carry_reflected(&c->fr, p, n, c->vj, c->ve, &r))
			continue; /* its light is C''s now */
		put_lobe(&r, cls, out, have);
	}
}
