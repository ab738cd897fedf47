/* shade_point — a surface point's terms blended over the viewpoints nearest the eye (shade.h). */
#include "render/shade.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "render/lobe_reproject.h"
#include "render/relight_mirror.h"
#include "render/lobe_table.h"
#include "render/ulr.h"

/* The map's tables of a cache (relight.h: none_g, red, kept when the cells change) swapped with another's. */
static void swap_map_tables(struct relight_cells *a, struct relight_cells *b)
{
	struct relight_cells t = *a;
	a->none_g = b->none_g;
	a->none_env = b->none_env;
	a->red = b->red;
	a->red_env = b->red_env;
	b->none_g = t.none_g;
	b->none_env = t.none_env;
	b->red = t.red;
	b->red_env = t.red_env;
}

/*
 * The model's cells for views at turntable angle tt (render_frame allocated
 * them): the slot that holds that angle, else an empty one (else the first),
 * holding the map's tables of the last slot until they are swapped back.
 */
static struct relight_cells *angle_cells(struct rnd_model *m, double tt)
{
	struct relight_cells *c = NULL, *maps = &m->relit_cells[m->n_relit_cells - 1];
	for (size_t i = 0; i + 1 < m->n_relit_cells && !c; i++)
		if (m->relit_cells[i].cell && m->relit_cells[i].view_tt == tt)
			c = &m->relit_cells[i];
	for (size_t i = 0; i + 1 < m->n_relit_cells && !c; i++)
		if (!m->relit_cells[i].cell)
			c = &m->relit_cells[i];
	c = c ? c : &m->relit_cells[0];
	swap_map_tables(c, maps);
	return c;
}

/*
 * The relit image of view v for the frame's map (empty when v has no PCA or
 * it failed). The cache's part (the cells, the weights: relight_view_begin)
 * runs under lz->mu; the rest, most of the time, outside it, so the threads
 * relight different views at once (one lock around all of it made a thread
 * wait while the other relit, at the start of every frame whose map is
 * new). ready[v]: 0 to be relit, RELIT_BUSY a thread is at it (the others
 * wait for lz->done), 1 ready.
 */
#define RELIT_BUSY 2
static const struct vt_image *lazy_relit(struct rnd_relit_lazy *lz, size_t v)
{
	struct rnd_view *vw = &lz->m->view[v];
	if (atomic_load_explicit(&lz->ready[v], memory_order_acquire) == 1)
		return &vw->relit;
	pthread_mutex_lock(&lz->mu);
	unsigned char st;
	while ((st = atomic_load_explicit(&lz->ready[v], memory_order_relaxed)) == RELIT_BUSY)
		pthread_cond_wait(&lz->done, &lz->mu);
	if (st == 1) {
		pthread_mutex_unlock(&lz->mu);
		return &vw->relit;
	}
	atomic_store_explicit(&lz->ready[v], RELIT_BUSY, memory_order_relaxed);
	struct vt_err e = { "" };
	struct relight_job j;
	struct relight_cells *c = angle_cells(lz->m, vw->turntable_deg);
	memset(&vw->relit, 0, sizeof(vw->relit));
	int rc = relight_view_begin(&lz->m->rig, &vw->pca, vw->turntable_deg, lz->env, lz->tt_deg, lz->flags, c,
				    lz->m->no_extrapolation ? NULL : &vw->smooth, &j, &e);
	swap_map_tables(c, &lz->m->relit_cells[lz->m->n_relit_cells - 1]);
	pthread_mutex_unlock(&lz->mu);
	if (!rc)
		rc = relight_view_finish(&j, &vw->relit, &e);
	int zero = 0;
	if (rc && atomic_compare_exchange_strong(&lz->rc, &zero, rc))
		snprintf(lz->msg, sizeof(lz->msg), "viewpoint p%03d c%d: %s", vw->pos, vw->camera, e.msg);
	pthread_mutex_lock(&lz->mu);
	atomic_store_explicit(&lz->ready[v], 1, memory_order_release);
	pthread_cond_broadcast(&lz->done);
	pthread_mutex_unlock(&lz->mu);
	return &vw->relit;
}

/* Whether v has a matte of a monitor in `mons` (bits 1 << RIG_BACK, 1 << RIG_BOTTOM). */
static bool view_has_em(const struct rnd_view *v, unsigned mons)
{
	return ((mons & (1u << RIG_BACK)) && v->em.data) || ((mons & (1u << RIG_BOTTOM)) && v->em_bottom.data);
}

/* Whether view v belongs in list li (SEL_*) of the views that see a point. */
static bool sel_wants(const struct rnd_view *v, unsigned mons, int li)
{
	switch (li) {
	case SEL_ALL:
		return true;
	case SEL_EM:
		return view_has_em(v, mons);
	case SEL_BACK:
		return (mons & (1u << RIG_BACK)) && v->em.data;
	default:
		return (mons & (1u << RIG_BOTTOM)) && v->em_bottom.data;
	}
}

/* The normal of pixel (x, y)'s centre ray's hull hit; false where it missed. */
static bool hit_normal(const struct shade_ctx *s, long x, long y, struct vec3 *n)
{
	size_t W = s->out->width, H = s->out->height;
	if (x < 0 || y < 0 || (size_t)x >= W || (size_t)y >= H)
		return false;
	const struct pix_hit *h = &s->hits[(size_t)y * W + (size_t)x];
	if (!(h->t >= 0))
		return false;
	*n = v3(h->n[0], h->n[1], h->n[2]);
	return true;
}

/*
 * The light arc's mirror term (render/relight_mirror.h) into c1: the blended
 * alpha of the views whose pixel no lamp lit, times the point's reflection of
 * the map, spread by the reflection's change across the pixel (twice the
 * normal's, from the neighbours' on either side, a box of variance 1/12 per
 * axis).
 */
static void mirror_term(const struct shade_ctx *s, size_t x, size_t y, const struct ray_hit *hit, const size_t *vi,
			const double *w, const double (*pxy)[2], size_t nsel, double c1[3])
{
	double sil = 0;
	for (size_t j = 0; j < nsel; j++) {
		const struct rnd_view *v = &s->m->view[vi[j]];
		if (!v->smooth.data || v->smooth.channels != RELIGHT_SMOOTH_CHANNELS)
			continue;
		double q, a;
		img_bilerp(&v->smooth, pxy[j][0], pxy[j][1], RELIGHT_SILENT_CHANNEL, 1, &q);
		img_bilerp(&v->alpha, pxy[j][0], pxy[j][1], 0, 1, &a);
		sil += w[j] * q * a;
	}
	if (!(sil > 1e-3))
		return;
	double var = 0;
	int nn = 0;
	for (int k = 0; k < 2; k++) {
		struct vec3 na, nb;
		long dx = k == 0, dy = k == 1;
		if (hit_normal(s, (long)x + dx, (long)y + dy, &na) && hit_normal(s, (long)x - dx, (long)y - dy, &nb)) {
			double g = v3_len(v3_sub(na, nb)); /* the normal's change over two pixels: the reflection's over one */
			var += g * g / 12;
			nn++;
		}
	}
	double rgb[3];
	if (rmirror_light(s->mirror_map, s->mirror_cov, &s->to_lab, v3_norm(v3_sub(hit->p, s->eye)), v3_norm(hit->n),
			  sqrt((nn ? var / nn : 0) + RMIRROR_DIR_SIGMA * RMIRROR_DIR_SIGMA), s->o.mirror_eta, rgb))
		for (int c = 0; c < 3; c++)
			c1[c] += sil * rgb[c];
}

void rnd_shade_point(const struct shade_ctx *s, struct shade_scratch *sc, size_t x, size_t y,
		     const struct ray_hit *hit, bool lobes, double *al_out, double c1[3], double e[2][3],
		     bool *unseen)
{
	struct rnd_model *m = s->m;
	const struct hull *h = &m->hull;
	size_t nvw = h->n_views;
	unsigned mons = s->o.em_monitors ? s->o.em_monitors : (1u << RIG_BACK) | (1u << RIG_BOTTOM);
	size_t nc = 0, vi[ULR_MAX_K];
	double w[ULR_MAX_K], pxy[ULR_MAX_K][2], al = 0;
	size_t nsel = 0;
	/* the views with mattes and their weights; per monitor, the views with its matte */
	size_t nN = 0, vN[ULR_MAX_K], nr[2] = { 0, 0 }, vr[2][ULR_MAX_K];
	double wN[ULR_MAX_K], pN[ULR_MAX_K][2], wr[2][ULR_MAX_K], pr[2][ULR_MAX_K][2];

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
		/* C'': that view alone (no monitor's matte is imputed: nr stays 0) */
		nN = 1;
		vN[0] = vi[0];
		wN[0] = 1;
		pN[0][0] = pxy[0][0];
		pN[0][1] = pxy[0][1];
	} else {
		/*
		 * ulr_weights keeps the k candidates of the largest cosine to the eye
		 * (ties: the earlier one), of those that see P and have it inside
		 * their image. The k of the largest cosine among the views that see P
		 * are kept as the views are read (list 0; list 1: those with a
		 * matte), and only they are projected: when all of them have P in
		 * their image they are ulr_weights' k, and a projection (with the
		 * lens) is made for a few views, not for all that see P. Else (P off
		 * a kept view's image, rare) every view is taken in the cosines'
		 * order until k are found. Either way the same k, handed to
		 * ulr_weights in the views' order.
		 */
		size_t k = s->o.k > ULR_MAX_K ? ULR_MAX_K : s->o.k < 1 ? 1 : s->o.k;
		struct vec3 ve = v3_sub(s->eye, hit->p);
		double lve = v3_len(ve);
		for (int pass = 0; pass < 2 && !nc; pass++) {
			size_t ne = 0, n2[SEL_LISTS] = { 0 }, top[SEL_LISTS][ULR_MAX_K];
			double tkey[SEL_LISTS][ULR_MAX_K];
			/* pass 0: the views whose visibility bit holds P, or that the eye sits on
			 * (a viewpoint the eye sits on sees this point: it is the first hit), in
			 * the views' order, one word of bits at a time; pass 1: every view */
			const uint64_t *vis = h->vis + (size_t)hit->point * h->vis_words;
			for (size_t wi = 0; wi * 64 < nvw; wi++) {
				uint64_t bits = pass ? ~(uint64_t)0 : vis[wi] | s->eye_on[wi];
				if (nvw - wi * 64 < 64)
					bits &= ((uint64_t)1 << (nvw - wi * 64)) - 1;
				for (; bits; bits &= bits - 1) {
					size_t hv = wi * 64 + (size_t)__builtin_ctzll(bits);
					const struct sel_view *q = &s->sv[hv];
					if (q->v < 0)
						continue;
					/* the cosine as ulr_weights has it */
					struct vec3 vc = v3_sub(q->c, hit->p);
					double l = v3_len(vc) * lve, cs = l > 0 ? v3_dot(vc, ve) / l : -2;
					sc->key[ne] = cs;
					sc->order[ne++] = hv;
					for (int li = 0; li < SEL_LISTS; li++) {
						if (!((q->want >> li) & 1))
							continue;
						if (n2[li] < k || cs > tkey[li][n2[li] - 1]) {
							size_t j = n2[li] < k ? n2[li]++ : n2[li] - 1;
							while (j > 0 && tkey[li][j - 1] < cs) {
								tkey[li][j] = tkey[li][j - 1];
								top[li][j] = top[li][j - 1];
								j--;
							}
							tkey[li][j] = cs;
							top[li][j] = hv;
						}
					}
				}
			}
			/* the lists by hull view, with P's projection */
			size_t lhv[SEL_LISTS][ULR_MAX_K], n3[SEL_LISTS] = { 0 };
			double pxc[SEL_LISTS][ULR_MAX_K][2];
			bool all_in = true;
			for (int li = 0; li < SEL_LISTS && all_in; li++)
				for (size_t j = 0; j < n2[li] && all_in; j++) {
					lhv[li][j] = top[li][j];
					all_in = rnd_view_project_in(&m->view[m->hull_to_view[top[li][j]]], hit->p,
							    &pxc[li][j][0], &pxc[li][j][1]);
				}
			if (all_in) {
				memcpy(n3, n2, sizeof(n3));
			} else {
				/* every view in the cosines' order (stable), projected until k are found */
				for (size_t r = 1; r < ne; r++) {
					double cs = sc->key[r];
					size_t hv = sc->order[r], j = r;
					while (j > 0 && sc->key[j - 1] < cs) {
						sc->key[j] = sc->key[j - 1];
						sc->order[j] = sc->order[j - 1];
						j--;
					}
					sc->key[j] = cs;
					sc->order[j] = hv;
				}
				memset(n3, 0, sizeof(n3));
				for (size_t r = 0; r < ne; r++) {
					size_t hv = sc->order[r], v = (size_t)s->sv[hv].v;
					double qx, qy;
					bool want[SEL_LISTS], any = false;
					for (int li = 0; li < SEL_LISTS; li++)
						any |= want[li] = n3[li] < k && ((s->sv[hv].want >> li) & 1);
					if (!any || !rnd_view_project_in(&m->view[v], hit->p, &qx, &qy))
						continue;
					for (int li = 0; li < SEL_LISTS; li++)
						if (want[li]) {
							lhv[li][n3[li]] = hv;
							pxc[li][n3[li]][0] = qx;
							pxc[li][n3[li]][1] = qy;
							n3[li]++;
						}
				}
			}
			if (!n3[SEL_ALL]) {
				if (pass == 0)
					*unseen = true;
				continue;
			}
			/* each list back in the views' order, weighted (ulr_weights) */
			size_t nw[SEL_LISTS], wv[SEL_LISTS][ULR_MAX_K];
			double ww[SEL_LISTS][ULR_MAX_K], wp[SEL_LISTS][ULR_MAX_K][2];
			for (int li = 0; li < SEL_LISTS; li++) {
				struct vec3 *cen = sc->cen + li * ULR_MAX_K;
				size_t slot[ULR_MAX_K], id[ULR_MAX_K];
				/* a list of the same views as an earlier one (often: every view with a
				 * matte has the back one) has its weights */
				int same = -1;
				for (int lj = 0; lj < li && same < 0; lj++)
					if (n3[lj] == n3[li] && !memcmp(lhv[lj], lhv[li], n3[li] * sizeof(size_t)))
						same = lj;
				if (same >= 0) {
					nw[li] = nw[same];
					memcpy(wv[li], wv[same], sizeof(wv[li]));
					memcpy(ww[li], ww[same], sizeof(ww[li]));
					memcpy(wp[li], wp[same], sizeof(wp[li]));
					continue;
				}
				for (size_t a2 = 0; a2 < n3[li]; a2++) {
					size_t b2 = a2;
					while (b2 > 0 && lhv[li][slot[b2 - 1]] > lhv[li][a2]) {
						slot[b2] = slot[b2 - 1];
						b2--;
					}
					slot[b2] = a2;
				}
				for (size_t a2 = 0; a2 < n3[li]; a2++)
					cen[a2] = m->view[m->hull_to_view[lhv[li][slot[a2]]]].cam.center;
				nw[li] = n3[li] ? ulr_weights(hit->p, s->eye, cen, n3[li], s->o.k, id, ww[li]) : 0;
				for (size_t j = 0; j < nw[li]; j++) {
					size_t a2 = slot[id[j]];
					wv[li][j] = (size_t)m->hull_to_view[lhv[li][a2]];
					wp[li][j][0] = pxc[li][a2][0];
					wp[li][j][1] = pxc[li][a2][1];
				}
			}
			nc = n3[SEL_ALL];
			nsel = nw[SEL_ALL];
			memcpy(vi, wv[SEL_ALL], sizeof(vi));
			memcpy(w, ww[SEL_ALL], sizeof(w));
			memcpy(pxy, wp[SEL_ALL], sizeof(pxy));
			/* C'': one blend over the views with mattes, each monitor's lobes from
			 * those of them that swept it (render.h) */
			nN = nw[SEL_EM];
			memcpy(vN, wv[SEL_EM], sizeof(vN));
			memcpy(wN, ww[SEL_EM], sizeof(wN));
			memcpy(pN, wp[SEL_EM], sizeof(pN));
			for (int mo = 0; mo < 2; mo++) {
				nr[mo] = nw[SEL_BACK + mo];
				memcpy(vr[mo], wv[SEL_BACK + mo], sizeof(vr[mo]));
				memcpy(wr[mo], ww[SEL_BACK + mo], sizeof(wr[mo]));
				memcpy(pr[mo], wp[SEL_BACK + mo], sizeof(pr[mo]));
			}
		}
	}
	for (size_t j = 0; j < nsel; j++) {
		const struct rnd_view *v = &m->view[vi[j]];
		double a, c3[3];
		if (s->only_view >= 0)
			a = img_px(&v->alpha, x, y)[0];
		else
			img_bilerp(&v->alpha, pxy[j][0], pxy[j][1], 0, 1, &a);
		al += w[j] * a;
		const struct vt_image *rl = s->relit ? lazy_relit(s->relit, vi[j]) : NULL;
		if (rl && rl->data) {
			if (s->only_view >= 0)
				for (int c = 0; c < 3; c++)
					c3[c] = img_px(rl, x, y)[c];
			else
				img_bilerp(rl, pxy[j][0], pxy[j][1], 0, 3, c3);
			for (int c = 0; c < 3; c++)
				c1[c] += w[j] * c3[c];
		}
	}
	if (s->mirror_cov && s->only_view < 0)
		mirror_term(s, x, y, hit, vi, w, pxy, nsel, c1);
	/* per monitor: each view's taps at this point, computed once (tap_set) */
	struct rnd_tap_cache tc[2];
	tc[0].n = tc[1].n = 0;
	/* the measured lobes of both monitors (env_blend.h: transmissive ones across the two) */
	if (lobes && (s->o.terms & RND_TERM_ENVMATTE) && nN)
		rnd_blend_joint(&s->bf, mons, hit->p, hit->n, vN, wN, nN, (const double(*)[2])pN, tc,
				s->o.per_monitor_lobes, e);
	for (int mo = 0; lobes && mo < 2; mo++) {
		if (!(s->o.terms & RND_TERM_ENVMATTE) || !(mons & (1u << mo)))
			continue;
		/*
		 * A view of the blend without this monitor's matte: its share is the
		 * monitor's term blended over the views that have it (ULR), but no more
		 * than its own mattes leave of its pixel: alpha minus its lobes of the
		 * other monitor (radiance is conserved, so a pixel's lobes hold at most
		 * its alpha), times 1 - g of its pixel. render.h.
		 */
		double cap[ULR_MAX_K][3], fac[ULR_MAX_K], own[ULR_MAX_K][2][3];
		bool need = false;
		for (size_t j = 0; j < nN && nr[mo]; j++) {
			const struct rnd_view *v = &m->view[vN[j]];
			fac[j] = 0;
			if (view_em(v, mo)->data)
				continue;
			/* a diffuse pixel's monitor light is its Lambertian term in C', as in rnd_blend_term */
			double aj, other[3], gd = 0;
			img_bilerp(&v->alpha, pN[j][0], pN[j][1], 0, 1, &aj);
			if (v->smooth.data && !m->no_extrapolation)
				img_bilerp(&v->smooth, pN[j][0], pN[j][1], 0, 1, &gd);
			rnd_blend_lobe_amp(v, 1 - mo, pN[j][0], pN[j][1], other);
			/* its own bundles on the other monitor, by class */
			rnd_blend_class_amp(&s->bf, 1 - mo, hit->p, hit->n, &vN[j], (const double[]){ 1 }, 1,
					(const double(*)[2])pN[j], &tc[1 - mo], own[j]);
			fac[j] = wN[j] * vt_max_lo(1 - gd, 0);
			for (int c = 0; c < 3; c++) {
				cap[j][c] = vt_max_lo(aj - other[c], 0);
				need |= fac[j] > 0 && cap[j][c] > 0;
			}
		}
		if (!need)
			continue;
		/*
		 * Each class's bundle as the views that swept this monitor see it: its
		 * amplitude here (camp) and on the other monitor (oamp). A view's own
		 * lobes of that class on the other monitor hold that much of the bundle
		 * already; it gets the rest, at most camp (render.h).
		 */
		double chat[3], crgb[2][3], camp[2][3], oamp[2][3];
		rnd_blend_term(&s->bf, mo, hit->p, hit->n, vr[mo], wr[mo], nr[mo], (const double(*)[2])pr[mo], &tc[mo],
			 chat, crgb, camp);
		rnd_blend_class_amp(&s->bf, 1 - mo, hit->p, hit->n, vr[mo], wr[mo], nr[mo], (const double(*)[2])pr[mo],
				&tc[1 - mo], oamp);
		for (size_t j = 0; j < nN; j++)
			for (int c = 0; fac[j] > 0 && c < 3; c++) {
				double ci = 0, ai = 0;
				for (int cls = 0; cls < 2; cls++) {
					if (!(camp[cls][c] > 0))
						continue;
					/* camp > 0 here, so fmin's operands may swap */
					double give = vt_min_hi(vt_max_lo(camp[cls][c] + oamp[cls][c] - own[j][cls][c], 0), camp[cls][c]);
					ci += give / camp[cls][c] * crgb[cls][c];
					ai += give;
				}
				double f = ai > cap[j][c] ? cap[j][c] / ai : 1;
				e[mo][c] += fac[j] * f * ci;
			}
	}
	*al_out = vt_min_hi(vt_max_lo(al, 0), 1);
}

void rnd_shade_sel_table(struct shade_ctx *s)
{
	const struct rnd_model *m = s->m;
	unsigned mons = s->o.em_monitors ? s->o.em_monitors : (1u << RIG_BACK) | (1u << RIG_BOTTOM);
	for (size_t hv = 0; hv < m->hull.n_views; hv++) {
		long v = m->hull_to_view[hv];
		struct sel_view *q = &s->sv[hv];
		q->v = v;
		q->want = 0;
		if (v < 0)
			continue;
		q->c = m->view[v].cam.center;
		for (int li = 0; li < SEL_LISTS; li++)
			q->want |= (unsigned)sel_wants(&m->view[v], mons, li) << li;
		if (!(v3_len(v3_sub(m->view[v].cam.center, s->eye)) > 1e-6))
			s->eye_on[hv / 64] |= (uint64_t)1 << (hv % 64);
	}
}
