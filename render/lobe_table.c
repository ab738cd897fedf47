/* lobe_table — lobes made ready for the renderer (lobe_table.h). */
#include "render/lobe_table.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "lib/parallel.h"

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

/* The view's lobe table for a monitor, rebuilt when its matte is not the one it was built from. */
static void build_lobes(struct rnd_view *v, int monitor, const struct mon_frame *fr)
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
		for (int k = 0; k < f.count; k++) {
			const struct em_lobe *l = &f.lobe[k];
			if (!rnd_lobe_ok(fr, l))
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
		}
	}
	t->first[n] = (uint32_t)nl;
	t->w = em->width;
	t->h = em->height;
	t->src = em->data;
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
			build_lobes(v, c->monitor, &fr);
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
		build_lobes(v, c->monitor, &fr);
	}
}

void rnd_model_floor_lobes(struct rnd_model *m, int threads)
{
	for (int mo = 0; mo < 2; mo++) {
		struct floor_ctx c = { m, mo };
		par_for(m->n_views, 1, threads, floor_views, &c);
	}
}
