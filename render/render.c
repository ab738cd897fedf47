#include "render/render.h"

#include <errno.h>
#include <pthread.h>
#include <stdatomic.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lib/monoclock.h"
#include "lib/parallel.h"
#include "render/depth_refine.h"
#include "render/env_blend.h"
#include "render/lobe_reproject.h"
#include "render/lobe_table.h"
#include "render/raycast.h"
#include "render/shade.h"
#include "render/relight.h"
#include "render/relight_mirror.h"
#include "render/ulr.h"

#define DEG (VT_PI / 180.0)

void rnd_opts_default(struct rnd_opts *o)
{
	memset(o, 0, sizeof(*o));
	o->terms = RND_TERM_ALL;
	o->em_monitors = (1u << RIG_BACK) | (1u << RIG_BOTTOM);
	o->k = 4;
	o->threads = 0;
	o->term_out = NULL;
	o->no_rim_lobes = false;
	o->no_depth_refine = false;
	o->per_monitor_lobes = false;
	o->carry_transmissive = true;
	o->fill_tol = RND_FILL_TOL;
	o->bg_tol = RND_BG_TOL;
	o->mirror_eta = RND_MIRROR_ETA;
}

/* ---- shading -------------------------------------------------------------- */

/* Whether pixel (x, y) is an anchor of the cast: depth-refined whatever its neighbours (every second pixel of every second row; cast_rows). */
static bool is_anchor(const struct shade_ctx *s, size_t x, size_t y)
{
	return s->tol <= 0 || (x % 2 == 0 && y % 2 == 0);
}

/*
 * The anchors around non-anchor pixel (x, y), into nb: its 2 neighbours
 * along the row or the column, or its 4 diagonal ones; how many of them lie
 * in the box x0 .. x1 - 1, y0 .. y1 - 1 (-1: not all of them).
 */
static int anchors_around(size_t x, size_t y, size_t x0, size_t y0, size_t x1, size_t y1, size_t nb[4][2])
{
	int n = 0;
	for (int k = 0; k < 4; k++) {
		long xi = (long)x, yj = (long)y;
		if (x % 2 && y % 2)
			xi += k & 1 ? 1 : -1, yj += k & 2 ? 1 : -1;
		else if (x % 2 && k < 2)
			xi += k ? 1 : -1;
		else if (y % 2 && k < 2)
			yj += k ? 1 : -1;
		else
			break;
		if (xi < (long)x0 || yj < (long)y0 || xi >= (long)x1 || yj >= (long)y1)
			return -1;
		nb[n][0] = (size_t)xi;
		nb[n++][1] = (size_t)yj;
	}
	return n;
}

/*
 * Every pixel's centre ray cast against the hull: the anchors (cast_phase 0),
 * then the others (1). A non-anchor whose anchors all met the hull and kept
 * its depth (depth_refine found no diffuse surface behind it: glass, a
 * mirror) keeps its own hull depth without the search (with fill_tol > 0).
 */
static void cast_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct shade_ctx *s = ctx;
	size_t W = s->out->width;
	(void)thread;
	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < W; x++) {
			struct vec3 o, d;
			struct ray_hit hit;
			struct pix_hit *ph = &s->hits[y * W + x];
			if (is_anchor(s, x, y) != (s->cast_phase == 0))
				continue;
			if (s->cast_mask && !s->cast_mask[y * W + x]) {
				ph->t = -1;
				continue;
			}
			rig_camera_ray(s->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			if (!ray_cast(&s->m->hull, s->m->grid, m3_apply(&s->to_obj, o), m3_apply(&s->to_obj, d),
				  &hit)) {
				ph->t = -1;
				continue;
			}
			bool refine = s->rf.hv != NULL;
			if (refine && s->cast_phase == 1) {
				size_t nb[4][2];
				int n = anchors_around(x, y, 0, 0, W, s->out->height, nb);
				bool kept = n > 0;
				for (int k = 0; k < n && kept; k++) {
					const struct pix_hit *q = &s->hits[nb[k][1] * W + nb[k][0]];
					kept = q->t >= 0 && q->kept;
				}
				refine = !kept;
			}
			/* a diffuse surface behind the hull's: where the views agree (depth_refine.h) */
			double t0 = hit.t;
			if (refine)
				hit.t = rnd_refine_frame_depth(&s->rf, (uint32_t)hit.point, m3_apply(&s->to_obj, o),
							       m3_apply(&s->to_obj, d), hit.t);
			ph->t = (float)hit.t;
			ph->kept = hit.t == t0;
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

/*
 * shade_point's result for a pixel whose centre ray meets the hull (its own
 * hit, lobes), kept for the frame's box of such pixels (shade_ctx.res): a
 * rim pixel's C'' is its neighbour's (rim_lobes), and a pixel between
 * shaded ones that agree takes their interpolation (shade_fill).
 */
struct shade_res {
	uint8_t state;          /* RES_NONE, RES_SHADED (shade_point), RES_MEAN (interpolated, shade_fill) */
	bool unseen;
	double al, c1[3], e[2][3];
};
enum { RES_NONE, RES_SHADED, RES_MEAN };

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

static struct shade_res *res_at(const struct shade_ctx *s, size_t x, size_t y)
{
	return &s->res[(y - s->by0) * s->bw + (x - s->bx0)];
}

/* Pixel (x, y)'s centre ray and its own hull hit (ph: its cast). */
static void own_hit(const struct shade_ctx *s, size_t x, size_t y, struct ray_hit *hit)
{
	const struct pix_hit *ph = &s->hits[y * s->out->width + x];
	struct vec3 o, d;
	rig_camera_ray(s->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
	hit->t = ph->t;
	hit->point = ph->point;
	hit->p = v3_madd(m3_apply(&s->to_obj, o), m3_apply(&s->to_obj, d), ph->t);
	hit->n = v3(ph->n[0], ph->n[1], ph->n[2]);
}

static void shade_res(const struct shade_ctx *s, struct shade_scratch *sc, size_t x, size_t y)
{
	struct shade_res *r = res_at(s, x, y);
	struct ray_hit hit;
	own_hit(s, x, y, &hit);
	rnd_shade_point(s, sc, x, y, &hit, true, &r->al, r->c1, r->e, &r->unseen);
	r->state = RES_SHADED;
}

static void rim_lobes(const struct shade_ctx *s, size_t qx, size_t qy, double al, double e[2][3])
{
	const struct shade_res *q = res_at(s, qx, qy);
	double f = q->al >= RND_RIM_MIN_ALPHA ? al / q->al : 0;
	for (int mo = 0; mo < 2; mo++)
		for (int c = 0; c < 3; c++)
			e[mo][c] = q->e[mo][c] * f;
}

static bool scratch_init(const struct shade_ctx *s, struct shade_scratch *sc)
{
	size_t nvw = s->m->hull.n_views;
	sc->cen = malloc(SEL_LISTS * ULR_MAX_K * sizeof(*sc->cen));
	sc->order = malloc((nvw ? nvw : 1) * sizeof(size_t));
	sc->key = malloc((nvw ? nvw : 1) * sizeof(double));
	return sc->cen && sc->order && sc->key;
}

static void scratch_free(struct shade_scratch *sc)
{
	free(sc->cen);
	free(sc->order);
	free(sc->key);
}

/*
 * The fill's coarsest spacing: shade_fill's levels are the grids of
 * FILL_STEP, FILL_STEP / 2, .., 2 pixels (a power of 2).
 */
#define FILL_STEP 4

bool rnd_fill_agree(const double v[][4], int n, double tol, double floor)
{
	double lo[4] = { INFINITY, INFINITY, INFINITY, INFINITY }, hi[4] = { -INFINITY, -INFINITY, -INFINITY, -INFINITY };
	double top = isfinite(floor) && floor > 0 ? floor : 0;
	if (!(tol > 0) || n <= 0)
		return false;
	/* fmin / fmax as comparisons (they are calls; a NaN is skipped either way) */
	for (int k = 0; k < n; k++)
		for (int i = 0; i < 4; i++) {
			double x = v[k][i], ax = fabs(x);
			lo[i] = x < lo[i] ? x : lo[i];
			hi[i] = x > hi[i] ? x : hi[i];
			if (i > 0)
				top = ax > top ? ax : top;
		}
	if (!(hi[0] - lo[0] <= tol))
		return false;
	for (int c = 1; c < 4; c++)
		if (!(hi[c] - lo[c] <= tol * top))
			return false;
	return true;
}

/* A result's alpha and alpha (C' + C'') per channel, as rnd_fill_agree reads them. */
static void res_terms(const struct shade_res *r, double v[4])
{
	v[0] = r->al;
	for (int c = 0; c < 3; c++)
		v[1 + c] = r->c1[c] + r->e[0][c] + r->e[1][c];
}

/* Whether the results q[0 .. n - 1] are all shaded or filled, seen, and agree (rnd_fill_agree). */
static bool res_agree(const struct shade_res *const *q, int n, double tol, double floor)
{
	double v[4][4];
	for (int k = 0; k < n; k++) {
		if (q[k]->state == RES_NONE || q[k]->unseen)
			return false;
		res_terms(q[k], v[k]);
	}
	return rnd_fill_agree((const double(*)[4])v, n, tol, floor);
}

/*
 * The fill's floor (shade_ctx.fill_floor): RND_FILL_FLOOR times the mean
 * over the frame's coarsest shaded pixels of their brightest channel of
 * alpha (C' + C'').
 */
static double fill_floor(const struct shade_ctx *s)
{
	double sum = 0;
	size_t n = 0;
	for (size_t i = 0; i < s->bw * s->bh; i++) {
		const struct shade_res *r = &s->res[i];
		double v[4], top = 0;
		if (r->state != RES_SHADED)
			continue;
		res_terms(r, v);
		for (int c = 1; c < 4; c++)
			top = fmax(top, fabs(v[c]));
		if (isfinite(top)) {
			sum += top;
			n++;
		}
	}
	return n ? RND_FILL_FLOOR * sum / (double)n : 0;
}

/*
 * Pixel (x, y) at the fill's level of spacing `step` (not on its grid): the
 * corners of its span on that grid (the 2 ends of its row's or column's
 * span when it lies on a grid line, else the 4 corners of its cell) into
 * q, with their bilinear weights into w; how many (0: the span leaves the
 * box, or a pixel of it, corners included, missed the hull: a silhouette
 * crosses it).
 */
static int span_corners(const struct shade_ctx *s, size_t x, size_t y, size_t step,
			const struct shade_res *q[4], double w[4])
{
	size_t x0 = x - x % step, y0 = y - y % step, x1 = x % step ? x0 + step : x0, y1 = y % step ? y0 + step : y0;
	if (x1 >= s->bx0 + s->bw || y1 >= s->by0 + s->bh || x0 < s->bx0 || y0 < s->by0)
		return 0;
	/* the misses in the span's rectangle, from the box's table of their counts */
	size_t a = y0 - s->by0, b = y1 + 1 - s->by0, l = x0 - s->bx0, r = x1 + 1 - s->bx0, sw = s->bw + 1;
	if (s->miss[b * sw + r] - s->miss[a * sw + r] - s->miss[b * sw + l] + s->miss[a * sw + l])
		return 0;
	double fx = (double)(x - x0) / (double)step, fy = (double)(y - y0) / (double)step;
	int n = 0;
	for (int k = 0; k < 4; k++) {
		size_t xi = k & 1 ? x1 : x0, yj = k & 2 ? y1 : y0;
		if (((k & 1) && x1 == x0) || ((k & 2) && y1 == y0))
			continue;
		q[n] = res_at(s, xi, yj);
		w[n++] = (x1 == x0 ? 1 : k & 1 ? fx : 1 - fx) * (y1 == y0 ? 1 : k & 2 ? fy : 1 - fy);
	}
	return n;
}

/*
 * The fill, one level (spacing s->step) per call, coarsest first: each
 * pixel between points of the level's grid whose span's corners
 * (span_corners: its 2 neighbours on the grid along the row or the column,
 * or its cell's 4) are shaded or filled, seen, and agree (rnd_fill_agree,
 * at tol (2 / step)^2: linear interpolation's error grows with the square
 * of the spacing, so a span twice as long must agree 4 times closer), and
 * whose span met the hull everywhere, takes their bilinear interpolation
 * (at spacing 2: their mean). Between levels the finer grid's points that
 * no coarser level filled are shaded (shade_grid); at the last level (2)
 * any pixel left is shaded. Why: at 512 x 512 a frame magnifies the
 * captured views about 3 times, so most pixels lie between pixels of
 * nearly the same terms (bench_frame: the cost against the lowest PSNR to
 * the frame shaded at every pixel); an edge, a highlight or a silhouette is
 * refined to the pixel, as image-space adaptive sampling does.
 */
static void shade_fill(void *ctx, size_t begin, size_t end, int thread)
{
	struct shade_ctx *s = ctx;
	struct shade_scratch sc;
	bool last = s->step <= 2, ok = !last || scratch_init(s, &sc);
	size_t n_filled = 0;
	(void)thread;
	for (size_t y = s->by0 + begin; y < s->by0 + end; y++)
		for (size_t x = s->bx0; x < s->bx0 + s->bw; x++) {
			struct shade_res *r = res_at(s, x, y);
			if (s->hits[y * s->out->width + x].t < 0 || r->state != RES_NONE ||
			    (x % s->step == 0 && y % s->step == 0))
				continue;
			const struct shade_res *q[4];
			double w[4];
			int n = span_corners(s, x, y, s->step, q, w);
			if (!res_agree(q, n, s->tol * (2.0 / (double)s->step) * (2.0 / (double)s->step), s->fill_floor)) {
				if (last && ok)
					shade_res(s, &sc, x, y);
				continue;
			}
			memset(r, 0, sizeof(*r));
			for (int k = 0; k < n; k++) {
				r->al += w[k] * q[k]->al;
				for (int c = 0; c < 3; c++) {
					r->c1[c] += w[k] * q[k]->c1[c];
					for (int mo = 0; mo < 2; mo++)
						r->e[mo][c] += w[k] * q[k]->e[mo][c];
				}
			}
			r->state = RES_MEAN;
			n_filled++;
		}
	atomic_fetch_add(&s->filled, n_filled);
	if (last)
		scratch_free(&sc);
}

/*
 * The points of a level's grid (spacing s->step: FILL_STEP first, 1 without
 * a fill) that no coarser level filled and whose centre ray meets the hull:
 * shaded.
 */
static void shade_grid(void *ctx, size_t begin, size_t end, int thread)
{
	struct shade_ctx *s = ctx;
	struct shade_scratch sc;
	(void)thread;
	if (!scratch_init(s, &sc)) {
		scratch_free(&sc);
		return; /* left RES_NONE: the last level shades them */
	}
	for (size_t y = s->by0 + begin; y < s->by0 + end; y++)
		for (size_t x = s->bx0; x < s->bx0 + s->bw; x++)
			if (x % s->step == 0 && y % s->step == 0 && s->hits[y * s->out->width + x].t >= 0 &&
			    res_at(s, x, y)->state == RES_NONE)
				shade_res(s, &sc, x, y);
	scratch_free(&sc);
}

/*
 * The map past the object at pixels xa .. xb - 1 of row y, none of which nor
 * a neighbour met the hull (most of a frame): env_lookup_run along the row,
 * within rnd_opts.bg_tol texels (0: each pixel's own lookup), in chunks of
 * BG_CHUNK directions (each chunk's ends looked up exactly).
 */
#define BG_CHUNK 128

static void background_run(const struct shade_ctx *s, size_t y, size_t xa, size_t xb)
{
	struct vec3 dir[BG_CHUNK], o;
	for (size_t x0 = xa; x0 < xb; x0 += BG_CHUNK) {
		size_t n = xb - x0 < BG_CHUNK ? xb - x0 : BG_CHUNK;
		for (size_t i = 0; i < n; i++)
			rig_camera_ray(s->cam, (double)(x0 + i) + 0.5, (double)y + 0.5, &o, &dir[i]);
		float *px = img_px(s->out, x0, y);
		env_lookup_run(s->env, dir, n, s->o.bg_tol, px, s->out->channels);
		for (size_t i = 0; i < n; i++) {
			if (s->o.term_out) {
				float *tp = img_px(s->o.term_out, x0 + i, y);
				for (int c = 0; c < 3; c++)
					tp[3 * RND_OUT_BACKGROUND + c] = px[i * s->out->channels + c];
			}
			if (s->alpha)
				img_px(s->alpha, x0 + i, y)[0] = 0;
		}
	}
}

/* Last pass: every pixel of the frame from the results, its rim and its background. */
static void shade_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct shade_ctx *s = ctx;
	struct shade_scratch sc;
	(void)thread;
	if (!scratch_init(s, &sc)) {
		scratch_free(&sc);
		return; /* rows stay background; counted as no object */
	}
	for (size_t y = begin; y < end; y++) {
		size_t n_obj = 0, n_unseen = 0, W = s->out->width;
		/* the pixels beyond a pixel of the box (the test for `near` below): the map alone */
		bool row_near = y + 1 >= s->by0 && y <= s->by0 + s->bh;
		size_t nx0 = !row_near ? W : s->bx0 >= 1 ? s->bx0 - 1 : 0;
		size_t nx1 = !row_near ? W : s->bx0 + s->bw + 1 < W ? s->bx0 + s->bw + 1 : W;
		background_run(s, y, 0, nx0);
		background_run(s, y, nx1, W);
		for (size_t x = nx0; x < nx1; x++) {
			struct vec3 o, d, bgd;
			double bg[3], rgb[3], al, e[2][3];
			rig_camera_ray(s->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			bgd = d;
			struct vec3 oo, dd;
			struct ray_hit hit;
			bool own, unseen;
			size_t qx, qy;
			float *px = img_px(s->out, x, y);
			float *tp = s->o.term_out ? img_px(s->o.term_out, x, y) : NULL;
			/* beyond a pixel of the box no pixel nor neighbour met the hull (most of a frame) */
			bool near = x + 1 >= s->bx0 && x <= s->bx0 + s->bw && y + 1 >= s->by0 && y <= s->by0 + s->bh;
			if (near) {
				oo = m3_apply(&s->to_obj, o);
				dd = m3_apply(&s->to_obj, d);
			}
			if (!near || !pixel_hit(s, x, y, oo, dd, &hit, &own, &qx, &qy) ||
			    res_at(s, qx, qy)->state == RES_NONE) {
				env_lookup(s->env, bgd, bg);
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
			if (own) {
				const struct shade_res *r = res_at(s, x, y);
				al = r->al;
				unseen = r->unseen;
				memcpy(rgb, r->c1, sizeof(rgb));
				memcpy(e, r->e, sizeof(e));
			} else {
				rnd_shade_point(s, &sc, x, y, &hit, false, &al, rgb, e, &unseen);
			}
			n_unseen += unseen && own;
			/* the map seen past the object, unless it covers the pixel */
			if (al < 1)
				env_lookup(s->env, bgd, bg);
			else
				bg[0] = bg[1] = bg[2] = 0;
			if (!own && al > 0 && !s->o.no_rim_lobes)
				rim_lobes(s, qx, qy, al, e);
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
	scratch_free(&sc);
}

/* The box of the pixels whose centre ray met the hull, and its results (RES_NONE); false: out of memory. */
static bool res_alloc(struct shade_ctx *s)
{
	size_t W = s->out->width, H = s->out->height, x0 = W, y0 = H, x1 = 0, y1 = 0;
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++)
			if (s->hits[y * W + x].t >= 0) {
				x0 = x < x0 ? x : x0, x1 = x > x1 ? x : x1;
				y0 = y < y0 ? y : y0, y1 = y > y1 ? y : y1;
			}
	if (x0 > x1 || y0 > y1)
		x0 = y0 = 0, x1 = y1 = 0;
	s->bx0 = x0;
	s->by0 = y0;
	s->bw = x1 - x0 + 1;
	s->bh = y1 - y0 + 1;
	s->res = calloc(s->bw * s->bh, sizeof(*s->res));
	if (!s->res || s->tol <= 0)
		return s->res != NULL;
	/* miss[j (bw + 1) + i]: the box's pixels above row j, left of column i, whose centre ray missed */
	size_t sw = s->bw + 1;
	s->miss = calloc(sw * (s->bh + 1), sizeof(*s->miss));
	if (!s->miss)
		return false;
	for (size_t j = 0; j < s->bh; j++)
		for (size_t i = 0; i < s->bw; i++)
			s->miss[(j + 1) * sw + i + 1] = s->miss[j * sw + i + 1] + s->miss[(j + 1) * sw + i] -
							s->miss[j * sw + i] + (s->hits[(s->by0 + j) * W + s->bx0 + i].t < 0);
	return true;
}

struct smooth_ctx {
	struct rnd_model *m;
	_Atomic int rc;
	char msg[256];
};

static void smooth_views(void *ctx, size_t begin, size_t end, int thread)
{
	struct smooth_ctx *c = ctx;
	(void)thread;
	for (size_t v = begin; v < end; v++) {
		struct rnd_view *vw = &c->m->view[v];
		struct vt_err e = { "" };
		if (!vw->has_pca || vw->smooth.data)
			continue;
		int rc = relight_smoothness(&c->m->rig, &vw->pca, &vw->smooth, &e), zero = 0;
		if (rc && atomic_compare_exchange_strong(&c->rc, &zero, rc))
			snprintf(c->msg, sizeof(c->msg), "viewpoint p%03d c%d: %s", vw->pos, vw->camera, e.msg);
	}
}

/*
 * Every view's Lambertian model, once per model (relight_smoothness). C'
 * relights with it, and C'' reads it too: a diffuse pixel's share of a
 * monitor it has no matte of (rnd_blend_term) and the depth of a diffuse
 * point (render/depth_refine.h), where alpha is read too. So a render of one
 * term, or of alpha alone, needs it as much as one of both, or it is not
 * that part of the full render.
 */
static int prepare_smooth(struct rnd_model *m, int threads, struct vt_err *err)
{
	if (m->no_extrapolation)
		return 0;
	struct smooth_ctx c = { m, 0, "" };
	par_for(m->n_views, 1, threads > 0 ? threads : par_threads(), smooth_views, &c);
	if (c.rc)
		return vt_errf(err, c.rc, "%s", c.msg);
	return 0;
}

/*
 * Make the model's relit images those of env at turntable angle tt_deg (the
 * smooth images made already: prepare_smooth): the relit images of another
 * map dropped; lz is set up for relighting the views as the frame needs them
 * (lazy_relit; relit_lazy_free after).
 */
static int prepare_relit(struct rnd_model *m, const struct env_map *env, double tt_deg, int threads,
			 struct rnd_relit_lazy *lz)
{
	memset(lz, 0, sizeof(*lz));
	if (m->relit_env != env->id || m->relit_tt_deg != tt_deg) {
		for (size_t v = 0; v < m->n_views; v++)
			img_free(&m->view[v].relit);
		m->relit_env = env->id;
		m->relit_tt_deg = tt_deg;
	}
	/* with a monitor's environment mattes its directions are theirs (render/relight.h) */
	for (size_t v = 0; v < m->n_views; v++) {
		if (m->view[v].em.data)
			lz->flags |= RELIGHT_SKIP_BACK;
		if (m->view[v].em_bottom.data)
			lz->flags |= RELIGHT_SKIP_BOTTOM;
	}
	if (!m->relit_cells) {
		if (!(m->relit_cells = calloc(m->n_views + 1, sizeof(*m->relit_cells))))
			return -ENOMEM;
		m->n_relit_cells = m->n_views + 1;
	}
	/*
	 * The map's tables for the views' Lambertian models (relight.h
	 * relight_map_tables) on every thread now, not on one under lz->mu when
	 * the first view is relit while the others wait for it.
	 */
	bool any_pca = false;
	for (size_t v = 0; v < m->n_views; v++)
		any_pca |= m->view[v].has_pca;
	if (any_pca && !m->no_extrapolation) {
		int rc = relight_map_tables(env, &m->relit_cells[m->n_relit_cells - 1], threads);
		if (rc)
			return rc;
	}
	lz->ready = calloc(m->n_views ? m->n_views : 1, sizeof(*lz->ready));
	if (!lz->ready)
		return -ENOMEM;
	for (size_t v = 0; v < m->n_views; v++)
		atomic_init(&lz->ready[v], m->view[v].relit.data || !m->view[v].has_pca);
	lz->m = m;
	lz->env = env;
	lz->tt_deg = tt_deg;
	pthread_mutex_init(&lz->mu, NULL);
	pthread_cond_init(&lz->done, NULL);
	atomic_init(&lz->rc, 0);
	return 0;
}

static void relit_lazy_free(struct rnd_relit_lazy *lz)
{
	if (!lz->ready)
		return;
	free((void *)lz->ready);
	pthread_mutex_destroy(&lz->mu);
	pthread_cond_destroy(&lz->done);
	lz->ready = NULL;
}

/* Omega_l at turntable angle tt: the lights of the first view with light images (render/coverage.h). */
static int mirror_cov(const struct rnd_model *m, double tt, struct cov *c)
{
	for (size_t v = 0; v < m->n_views; v++) {
		const struct pca_model *p = &m->view[v].pca;
		if (!m->view[v].has_pca || !p->n_images)
			continue;
		int *li = malloc(p->n_images * sizeof(int));
		double *ro = malloc(p->n_images * sizeof(double));
		int rc = li && ro ? 0 : -ENOMEM;
		for (size_t j = 0; !rc && j < p->n_images; j++) {
			li[j] = p->light[j];
			ro[j] = p->rotation_deg[j];
		}
		if (!rc)
			rc = cov_init(&m->rig, tt, NULL, li, ro, p->n_images, c, NULL);
		free(li);
		free(ro);
		return rc;
	}
	return -VT_EMISSING;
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
	s.bf = (struct rnd_blend_frame){ .m = m, .env = env, .to_lab = s.to_lab, .eye = s.eye,
				     .carry_transmissive = s.o.carry_transmissive };
	{
		/* the monitors where the eye stands (a carried lobe stays on its monitor) */
		struct rnd_view ev;
		memset(&ev, 0, sizeof(ev));
		ev.turntable_deg = tt_deg;
		rnd_view_set_monitors(&m->rig, &ev);
		for (int mo = 0; mo < 2; mo++)
			view_frame(&ev, mo, &s.bf.mon[mo]);
	}
	s.only_view = only_view;
	atomic_init(&s.filled, 0);
	double e[3] = { s.eye.x, s.eye.y, s.eye.z };
	if (hull_occupancy(&m->hull, e) > 0.5)
		return vt_errf(err, -VT_ERANGE,
			       "render: the camera at (%.1f, %.1f, %.1f) mm is inside the object's hull",
			       cam->center.x, cam->center.y, cam->center.z);
	if (s.o.terms & RND_TERM_ENVMATTE)
		rnd_model_floor_lobes(m, s.o.threads);
	struct rnd_relit_lazy lz = { 0 };
	if ((rc = prepare_smooth(m, s.o.threads, err)))
		return rc;
	if ((s.o.terms & RND_TERM_REFLECT) && (rc = prepare_relit(m, env, tt_deg, s.o.threads, &lz))) {
		relit_lazy_free(&lz);
		return vt_errf(err, rc, "render: out of memory");
	}
	s.relit = lz.ready ? &lz : NULL;
	/* the mirror term of Omega_l (relight_mirror.h): the map masked to it, kept for the next frame */
	struct cov mcov;
	bool have_mcov = false;
	if (s.relit && only_view < 0 && s.o.mirror_eta > 1 && !m->no_extrapolation) {
		have_mcov = !mirror_cov(m, tt_deg, &mcov);
		if (have_mcov && (m->mirror_env != env->id || m->mirror_tt != tt_deg || !m->mirror_map.n_levels)) {
			env_free(&m->mirror_map);
			m->mirror_env = 0;
			if ((rc = rmirror_map(env, &mcov, &m->mirror_map, err))) {
				cov_free(&mcov);
				relit_lazy_free(&lz);
				return rc;
			}
			m->mirror_env = env->id;
			m->mirror_tt = tt_deg;
		}
		s.mirror_cov = have_mcov ? &mcov : NULL;
		s.mirror_map = have_mcov ? &m->mirror_map : NULL;
	}
	double t_prep = mono_s();
	if ((rc = img_alloc(out, cam->width, cam->height, 3, err))) {
		relit_lazy_free(&lz);
		if (have_mcov)
			cov_free(&mcov);
		return rc;
	}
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
	s.eye_on = calloc(m->hull.vis_words ? m->hull.vis_words : 1, sizeof(uint64_t));
	s.sv = calloc(m->hull.n_views ? m->hull.n_views : 1, sizeof(*s.sv));
	if (!s.eye_on || !s.sv) {
		rc = -ENOMEM;
		goto fail;
	}
	rnd_shade_sel_table(&s);
	s.cast_mask = malloc(cam->width * cam->height);
	if (s.cast_mask && !ray_pinhole_mask(&m->hull, cam, &s.to_lab, s.cast_mask)) {
		free(s.cast_mask);
		s.cast_mask = NULL;
	}
	if (only_view < 0 && !s.o.no_depth_refine && !m->no_extrapolation &&
	    (rc = rnd_refine_begin(m, s.eye, s.o.k, &s.rf)))
		goto fail;
	/* a captured viewpoint's render reproduces its composite pixel by pixel: every pixel shaded */
	bool on_view = false;
	for (size_t i = 0; i < m->hull.vis_words; i++)
		on_view |= s.eye_on[i] != 0;
	s.tol = only_view >= 0 || on_view || !isfinite(s.o.fill_tol) ? 0 : s.o.fill_tol;
	par_for(cam->height, 1, s.o.threads, cast_rows, &s);
	s.cast_phase = 1;
	if (s.tol > 0)
		par_for(cam->height, 1, s.o.threads, cast_rows, &s);
	rnd_refine_end(&s.rf);
	free(s.cast_mask);
	s.cast_mask = NULL;
	double t_shade = mono_s();
	if (!res_alloc(&s)) {
		rc = -ENOMEM;
		goto fail;
	}
	s.step = s.tol > 0 ? FILL_STEP : 1;
	par_for(s.bh, 2, s.o.threads, shade_grid, &s);
	if (s.tol > 0)
		s.fill_floor = fill_floor(&s);
	for (; s.tol > 0 && s.step >= 2; s.step /= 2) {
		if (s.step < FILL_STEP)
			par_for(s.bh, 2, s.o.threads, shade_grid, &s);
		par_for(s.bh, 2, s.o.threads, shade_fill, &s);
	}
	par_for(cam->height, 8, s.o.threads, shade_rows, &s);
	free(s.res);
	free(s.miss);
	s.res = NULL;
	s.miss = NULL;
	if (lz.ready && lz.rc) {
		rc = vt_errf(err, lz.rc, "%s", lz.msg);
		goto fail;
	}
	relit_lazy_free(&lz);
	if (have_mcov)
		cov_free(&mcov);
	free(s.eye_on);
	free(s.sv);
	if (stats) {
		stats->s_prepare = t_prep - t0;
		stats->s_cast = t_shade - t_cast;
		stats->s_shade = mono_s() - t_shade;
		stats->filled = atomic_load(&s.filled);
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
	if (have_mcov)
		cov_free(&mcov);
	free(s.res);
	free(s.miss);
	rnd_refine_end(&s.rf);
	free(s.cast_mask);
	relit_lazy_free(&lz);
	free(s.eye_on);
	free(s.sv);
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

