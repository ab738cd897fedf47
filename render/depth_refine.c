#include "render/depth_refine.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "render/relight.h"
#include "render/ulr.h"

#define DEG (VT_PI / 180.0)
#define REFINE_MAX_CAND 512 /* candidate viewpoints read per point (more: the first ones) */

/*
 * The views' disagreement at p: the weighted spread of their Lambertian
 * vectors (object frame) over their weighted mean square, plus 1 - g and the
 * weight of the views p falls outside of; *g the blended g. INFINITY when
 * views of less than half the weight see p in their image.
 */
static double disagreement(const struct rnd_model *m, const size_t *vi, const double *w, const struct mat3 *rot,
			   size_t n, struct vec3 p, double *g)
{
	double b[ULR_MAX_K][9], wsum = 0, gs = 0, mean[9] = { 0 };
	bool in[ULR_MAX_K];
	*g = 0;
	for (size_t j = 0; j < n; j++) {
		const struct rnd_view *v = &m->view[vi[j]];
		double px, py, s[10];
		in[j] = rnd_view_project_in(v, p, &px, &py);
		if (!in[j])
			continue;
		img_bilerp(&v->smooth, px, py, 0, 10, s); /* g, then b_c per channel */
		for (int c = 0; c < 3; c++) {
			struct vec3 bo = m3_apply(&rot[j], v3(s[1 + 3 * c], s[2 + 3 * c], s[3 + 3 * c]));
			b[j][3 * c] = bo.x;
			b[j][3 * c + 1] = bo.y;
			b[j][3 * c + 2] = bo.z;
		}
		wsum += w[j];
		gs += w[j] * s[0];
		for (int q = 0; q < 9; q++)
			mean[q] += w[j] * b[j][q];
	}
	if (!(wsum >= 0.5))
		return INFINITY;
	*g = gs / wsum;
	double spread = 0, size = 0;
	for (int q = 0; q < 9; q++)
		mean[q] /= wsum;
	for (size_t j = 0; j < n; j++) {
		if (!in[j])
			continue;
		for (int q = 0; q < 9; q++) {
			double d = b[j][q] - mean[q];
			spread += w[j] * d * d;
			size += w[j] * b[j][q] * b[j][q];
		}
	}
	spread /= wsum;
	size /= wsum;
	return (size > 0 ? spread / size : 1) + (1 - *g) + (1 - wsum);
}

int rnd_refine_begin(const struct rnd_model *m, struct vec3 eye, size_t k, struct rnd_refine_frame *f)
{
	const struct hull *h = &m->hull;
	memset(f, 0, sizeof(*f));
	f->m = m;
	f->eye = eye;
	f->k = k > ULR_MAX_K ? ULR_MAX_K : k;
	f->hv = calloc(h->n_views ? h->n_views : 1, sizeof(*f->hv));
	f->cand = calloc(h->vis_words ? h->vis_words : 1, sizeof(*f->cand));
	if (!f->hv || !f->cand) {
		rnd_refine_end(f);
		return -ENOMEM;
	}
	for (size_t hv = 0; hv < h->n_views; hv++) {
		long v = m->hull_to_view[hv];
		f->hv[hv].v = v;
		if (v < 0)
			continue;
		const struct rnd_view *vw = &m->view[v];
		/* the eye on a viewpoint: that view's own image (as render.c's eye_on), at the hull's depth */
		if (!(v3_len(v3_sub(vw->cam.center, eye)) > 1e-6))
			f->off = true;
		f->hv[hv].c = vw->cam.center;
		f->hv[hv].rot = m3_rot_z(-vw->turntable_deg * DEG);
		if (vw->smooth.data)
			f->cand[hv / 64] |= (uint64_t)1 << (hv % 64);
	}
	return 0;
}

void rnd_refine_end(struct rnd_refine_frame *f)
{
	free(f->hv);
	free(f->cand);
	f->hv = NULL;
	f->cand = NULL;
}

double rnd_refine_frame_depth(const struct rnd_refine_frame *f, uint32_t point, struct vec3 o, struct vec3 d,
			      double t0)
{
	const struct rnd_model *m = f->m;
	const struct hull *h = &m->hull;
	struct vec3 cen[REFINE_MAX_CAND], p0 = v3_madd(o, d, t0);
	size_t cv[REFINE_MAX_CAND], nc = 0, idx[ULR_MAX_K], vi[ULR_MAX_K], k = f->k;
	double w[ULR_MAX_K];
	struct mat3 rot[ULR_MAX_K];
	if (!(h->spacing > 0) || (size_t)point >= h->n_points || f->off)
		return t0;
	/*
	 * The candidates as the renderer has them: the views whose visibility bit
	 * holds the point and whose image holds it. ulr_weights keeps the k of the
	 * largest cosine to the eye, so those k are found first by the cosine
	 * alone and only they are projected; when one of them misses its image,
	 * every view is projected (rare). The views are read in their order, one
	 * word of visibility bits at a time.
	 */
	struct vec3 ve = v3_sub(f->eye, p0);
	double lve = v3_len(ve), key[ULR_MAX_K];
	size_t top[ULR_MAX_K], nt = 0;
	const uint64_t *vis = h->vis + (size_t)point * h->vis_words;
	for (size_t wi = 0; wi < h->vis_words; wi++)
		for (uint64_t bits = vis[wi] & f->cand[wi]; bits; bits &= bits - 1) {
			size_t hv = wi * 64 + (size_t)__builtin_ctzll(bits);
			struct vec3 vc = v3_sub(f->hv[hv].c, p0);
			double l = v3_len(vc) * lve, cs = l > 0 ? v3_dot(vc, ve) / l : -2;
			if (nt < k || cs > key[nt - 1]) {
				size_t j = nt < k ? nt++ : nt - 1;
				for (; j > 0 && key[j - 1] < cs; j--) {
					key[j] = key[j - 1];
					top[j] = top[j - 1];
				}
				key[j] = cs;
				top[j] = hv;
			}
		}
	bool all_in = true;
	for (size_t j = 0; j < nt && all_in; j++) {
		double px, py;
		all_in = rnd_view_project_in(&m->view[f->hv[top[j]].v], p0, &px, &py);
		cen[nc] = f->hv[top[j]].c;
		cv[nc++] = top[j];
	}
	if (!all_in) {
		nc = 0;
		for (size_t wi = 0; wi < h->vis_words; wi++)
			for (uint64_t bits = vis[wi] & f->cand[wi]; bits && nc < REFINE_MAX_CAND; bits &= bits - 1) {
				size_t hv = wi * 64 + (size_t)__builtin_ctzll(bits);
				double px, py;
				if (!rnd_view_project_in(&m->view[f->hv[hv].v], p0, &px, &py))
					continue;
				cen[nc] = f->hv[hv].c;
				cv[nc++] = hv;
			}
	}
	size_t n = nc ? ulr_weights(p0, f->eye, cen, nc, k, idx, w) : 0;
	if (n < 2) /* one view (the eye on a viewpoint) agrees with itself at every depth */
		return t0;
	for (size_t j = 0; j < n; j++) {
		vi[j] = (size_t)f->hv[cv[idx[j]]].v;
		rot[j] = f->hv[cv[idx[j]]].rot;
	}
	double g0, c0 = disagreement(m, vi, w, rot, n, p0, &g0);
	if (!isfinite(c0) || g0 < 0.5 * RND_REFINE_MIN_G)
		return t0;
	/* every second spacing, then the spacings either side of the best (half the reads) */
	double best = c0, tb = t0;
	int ib = 0;
	for (int i = 2; i <= RND_REFINE_STEPS; i += 2) {
		double t = t0 + (double)i * h->spacing, g;
		struct vec3 p = v3_madd(o, d, t);
		if (hull_occupancy(h, (const double[3]){ p.x, p.y, p.z }) < 0.5)
			break;
		double c = disagreement(m, vi, w, rot, n, p, &g);
		if (c < best && g >= RND_REFINE_MIN_G) {
			best = c;
			tb = t;
			ib = i;
		}
	}
	for (int s = -1; ib && s <= 1; s += 2) {
		double t = t0 + (double)(ib + s) * h->spacing, g;
		double c = disagreement(m, vi, w, rot, n, v3_madd(o, d, t), &g);
		if (c < best && g >= RND_REFINE_MIN_G) {
			best = c;
			tb = t;
		}
	}
	return best < RND_REFINE_GAIN * c0 ? tb : t0;
}

double rnd_refine_depth(const struct rnd_model *m, uint32_t point, struct vec3 o, struct vec3 d, double t0,
			struct vec3 eye, size_t k)
{
	struct rnd_refine_frame f;
	if (rnd_refine_begin(m, eye, k, &f))
		return t0;
	double t = rnd_refine_frame_depth(&f, point, o, d, t0);
	rnd_refine_end(&f);
	return t;
}
