#include "render/raycast.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_HITS 16

struct ray_grid {
	double bmin[3], cell;
	size_t dim[3];
	size_t *start;          /* cells + 1 */
	uint32_t *idx;          /* point indices */
	double *pd;             /* per point: p[3], n[3], radius^2 as doubles (GRID_PD apart): what
				 * ray_cast tests, converted once, not at each of a ray's ~200 disk tests */
	uint8_t *far;           /* per cell: its Chebyshev distance in cells to the nearest cell
				 * holding a disk (0: it holds one), at most GRID_FAR (grid_far) */
};
#define GRID_PD 8
#define GRID_FAR 32

/*
 * g->far from the cells' lists: a cell at distance r > 0 is one the cube of
 * radius r - 1 around it leaves empty of disks, and ray_cast crosses that
 * cube in one step. Why: a frame's centre ray walked 41 cells to its hit, 4
 * of them holding a disk (beer demo scan, bench_frame), and the empty ones
 * were most of the cast. Made by dilating the non-empty cells one cell (the
 * 3 x 3 x 3 cube, separably) GRID_FAR times.
 */
static int grid_far(struct ray_grid *g, size_t n_cells)
{
	uint8_t *in = malloc(n_cells), *tmp = malloc(n_cells);
	g->far = malloc(n_cells);
	if (!in || !tmp || !g->far) {
		free(in);
		free(tmp);
		return -ENOMEM;
	}
	size_t st[3] = { 1, g->dim[0], g->dim[0] * g->dim[1] };
	for (size_t c = 0; c < n_cells; c++) {
		in[c] = g->start[c + 1] > g->start[c];
		g->far[c] = in[c] ? 0 : GRID_FAR;
	}
	for (int r = 1; r < GRID_FAR; r++) {
		/* in: the cells within r - 1 of a disk's; dilated by one cell along each axis in turn */
		for (int k = 0; k < 3; k++) {
			memcpy(tmp, in, n_cells);
			for (size_t c = 0; c < n_cells; c++) {
				size_t x = c / st[k] % g->dim[k];
				in[c] = tmp[c] | (x > 0 && tmp[c - st[k]]) | (x + 1 < g->dim[k] && tmp[c + st[k]]);
			}
		}
		for (size_t c = 0; c < n_cells; c++)
			if (in[c] && g->far[c] == GRID_FAR)
				g->far[c] = (uint8_t)r;
	}
	free(in);
	free(tmp);
	return 0;
}

void ray_grid_free(struct ray_grid *g)
{
	if (!g)
		return;
	free(g->start);
	free(g->idx);
	free(g->pd);
	free(g->far);
	free(g);
}

int ray_grid_build(const struct hull *h, struct ray_grid **out)
{
	struct ray_grid *g = calloc(1, sizeof(*g));
	if (!g)
		return -ENOMEM;
	g->cell = 2 * h->spacing;
	size_t n_cells = 1;
	for (int k = 0; k < 3; k++) {
		g->bmin[k] = h->bmin[k] - h->spacing;
		g->dim[k] = (size_t)ceil((h->bmax[k] - h->bmin[k] + 2 * h->spacing) / g->cell) + 1;
		n_cells *= g->dim[k];
	}
	g->start = calloc(n_cells + 1, sizeof(size_t));
	g->pd = malloc((h->n_points ? h->n_points : 1) * GRID_PD * sizeof(double));
	if (!g->start || !g->pd) {
		ray_grid_free(g);
		return -ENOMEM;
	}
	for (size_t i = 0; i < h->n_points; i++) {
		const struct hull_point *p = &h->pt[i];
		double *q = g->pd + GRID_PD * i;
		for (int k = 0; k < 3; k++) {
			q[k] = p->p[k];
			q[3 + k] = p->n[k];
		}
		q[6] = (double)p->radius * p->radius;
		q[7] = 0;
	}
	for (int pass = 0; pass < 2; pass++) {
		for (size_t i = 0; i < h->n_points; i++) {
			const struct hull_point *p = &h->pt[i];
			size_t lo[3], hi[3];
			for (int k = 0; k < 3; k++) {
				double a = (p->p[k] - p->radius - g->bmin[k]) / g->cell;
				double b = (p->p[k] + p->radius - g->bmin[k]) / g->cell;
				lo[k] = (size_t)fmax(0, floor(a));
				hi[k] = (size_t)fmin((double)g->dim[k] - 1, floor(b));
			}
			for (size_t z = lo[2]; z <= hi[2]; z++)
				for (size_t y = lo[1]; y <= hi[1]; y++)
					for (size_t x = lo[0]; x <= hi[0]; x++) {
						size_t c = (z * g->dim[1] + y) * g->dim[0] + x;
						if (pass == 0)
							g->start[c + 1]++;
						else
							g->idx[g->start[c]++] = (uint32_t)i;
					}
		}
		if (pass == 0) {
			for (size_t c = 0; c < n_cells; c++)
				g->start[c + 1] += g->start[c];
			g->idx = malloc((g->start[n_cells] ? g->start[n_cells] : 1) * sizeof(uint32_t));
			if (!g->idx) {
				ray_grid_free(g);
				return -ENOMEM;
			}
		} else {
			/* start[c] advanced to the end of cell c: shift back */
			for (size_t c = n_cells; c > 0; c--)
				g->start[c] = g->start[c - 1];
			g->start[0] = 0;
		}
	}
	if (grid_far(g, n_cells)) {
		ray_grid_free(g);
		return -ENOMEM;
	}
	*out = g;
	return 0;
}


/*
 * The cell of the ray o + t dd at t (just past it) into c, clamped to the
 * grid, and the DDA's steps from there: the ray's next cell face per axis
 * (tnext) and the t between faces (tdelta).
 */
static void seat(const struct ray_grid *g, const double oo[3], const double dd[3], double t, long c[3],
		 long step[3], double tnext[3], double tdelta[3])
{
	for (int k = 0; k < 3; k++) {
		double x = (oo[k] + (t + 1e-9) * dd[k] - g->bmin[k]) / g->cell;
		c[k] = (long)floor(x);
		if (c[k] < 0)
			c[k] = 0;
		if (c[k] >= (long)g->dim[k])
			c[k] = (long)g->dim[k] - 1;
		if (dd[k] > 0) {
			step[k] = 1;
			tnext[k] = (g->bmin[k] + (double)(c[k] + 1) * g->cell - oo[k]) / dd[k];
			tdelta[k] = g->cell / dd[k];
		} else if (dd[k] < 0) {
			step[k] = -1;
			tnext[k] = (g->bmin[k] + (double)c[k] * g->cell - oo[k]) / dd[k];
			tdelta[k] = -g->cell / dd[k];
		} else {
			step[k] = 0;
			tnext[k] = 1e30;
			tdelta[k] = 1e30;
		}
	}
}

bool ray_cast(const struct hull *h, const struct ray_grid *g, struct vec3 o, struct vec3 d,
	      struct ray_hit *out)
{
	double oo[3] = { o.x, o.y, o.z }, dd[3] = { d.x, d.y, d.z }, t0 = 0, t1 = 1e30;
	for (int k = 0; k < 3; k++) {
		double lo = g->bmin[k], hi = g->bmin[k] + (double)g->dim[k] * g->cell;
		if (fabs(dd[k]) < 1e-12) {
			if (oo[k] < lo || oo[k] > hi)
				return false;
			continue;
		}
		double a = (lo - oo[k]) / dd[k], b = (hi - oo[k]) / dd[k];
		if (a > b) {
			double s = a;
			a = b;
			b = s;
		}
		t0 = fmax(t0, a);
		t1 = fmin(t1, b);
	}
	if (t0 >= t1)
		return false;
	long c[3], step[3];
	double tnext[3], tdelta[3];
	seat(g, oo, dd, t0, c, step, tnext, tdelta);
	double best = 1e30;
	size_t best_i = 0;
	double ht[MAX_HITS];
	size_t hi_[MAX_HITS], nh = 0;
	bool jumped = false;
	for (;;) {
		size_t ci = ((size_t)c[2] * g->dim[1] + (size_t)c[1]) * g->dim[0] + (size_t)c[0];
		int far = g->far[ci];
		if (far >= 2 && !jumped) {
			/* no disk within far - 1 cells of this one: on to where the ray leaves that cube */
			double tj = 1e30;
			for (int k = 0; k < 3; k++)
				if (step[k]) {
					long face = step[k] > 0 ? c[k] + far : c[k] - far + 1;
					double tk = (g->bmin[k] + (double)face * g->cell - oo[k]) / dd[k];
					tj = tk < tj ? tk : tj;
				}
			if (best <= tj || tj > t1)
				break;
			seat(g, oo, dd, tj, c, step, tnext, tdelta);
			/* an ordinary step next: a seat rounded back into the cube still moves on */
			jumped = true;
			continue;
		}
		jumped = false;
		for (size_t s = g->start[ci]; s < g->start[ci + 1]; s++) {
			const double *pd = g->pd + GRID_PD * (size_t)g->idx[s];
			struct vec3 nn = v3(pd[3], pd[4], pd[5]);
			double den = v3_dot(d, nn);
			if (den > -1e-3)
				continue;
			struct vec3 pp = v3(pd[0], pd[1], pd[2]);
			double t = v3_dot(v3_sub(pp, o), nn) / den;
			if (t <= 0)
				continue;
			struct vec3 q = v3_sub(v3_madd(o, d, t), pp);
			if (v3_dot(q, q) > pd[6])
				continue;
			if (t < best) {
				best = t;
				best_i = g->idx[s];
			}
			if (nh < MAX_HITS) {
				ht[nh] = t;
				hi_[nh++] = g->idx[s];
			}
		}
		int k = tnext[0] < tnext[1] ? (tnext[0] < tnext[2] ? 0 : 2) : (tnext[1] < tnext[2] ? 1 : 2);
		double texit = tnext[k];
		if (best <= texit || texit > t1)
			break;
		c[k] += step[k];
		if (c[k] < 0 || c[k] >= (long)g->dim[k])
			break;
		tnext[k] += tdelta[k];
	}
	if (best >= 1e30)
		return false;
	struct vec3 n = v3(0, 0, 0);
	for (size_t j = 0; j < nh; j++) {
		if (ht[j] > best + h->spacing)
			continue;
		const struct hull_point *p = &h->pt[hi_[j]];
		double w = 1.0 / (1.0 + (ht[j] - best) / h->spacing);
		n = v3_madd(n, v3(p->n[0], p->n[1], p->n[2]), w);
	}
	const struct hull_point *bp = &h->pt[best_i];
	if (v3_len(n) < 1e-9)
		n = v3(bp->n[0], bp->n[1], bp->n[2]);
	out->t = best;
	out->point = best_i;
	out->p = v3_madd(o, d, best);
	out->n = v3_norm(n);
	return true;
}

bool ray_pinhole_mask(const struct hull *h, const struct rig_camera *cam, const struct mat3 *to_lab,
		      uint8_t *mask)
{
	const double *k = cam->dist;
	long W = (long)cam->width, H = (long)cam->height;
	if (k[0] || k[1] || k[2] || k[3] || k[4] || !(cam->fx > 0) || !(cam->fy > 0))
		return false;
	memset(mask, 0, (size_t)W * (size_t)H);
	for (size_t i = 0; i < h->n_points; i++) {
		const struct hull_point *pt = &h->pt[i];
		struct vec3 c = m3_apply(&cam->R, v3_sub(m3_apply(to_lab, v3(pt->p[0], pt->p[1], pt->p[2])),
							 cam->center));
		/* a little over the radius: float rounding of the disk test must not matter */
		double r = (double)pt->radius * (1 + 1e-6) + 1e-6;
		if (!(c.z - r > 1e-9))
			return false;
		/* x / z over the box [c - r, c + r]: extreme at its corners */
		double xa = (c.x - r) / (c.z - r), xb = (c.x - r) / (c.z + r);
		double xc = (c.x + r) / (c.z - r), xd = (c.x + r) / (c.z + r);
		double ya = (c.y - r) / (c.z - r), yb = (c.y - r) / (c.z + r);
		double yc = (c.y + r) / (c.z - r), yd = (c.y + r) / (c.z + r);
		double u0 = cam->fx * fmin(xa, xb) + cam->cx, u1 = cam->fx * fmax(xc, xd) + cam->cx;
		double v0 = cam->fy * fmin(ya, yb) + cam->cy, v1 = cam->fy * fmax(yc, yd) + cam->cy;
		/* pixel x's centre ray is at x + 0.5; one pixel more on each side */
		double fx0 = floor(u0 - 1.5), fx1 = ceil(u1 + 0.5), fy0 = floor(v0 - 1.5), fy1 = ceil(v1 + 0.5);
		if (!(fx1 >= 0 && fy1 >= 0 && fx0 < (double)W && fy0 < (double)H))
			continue; /* off the image (or not finite) */
		long x0 = fx0 < 0 ? 0 : (long)fx0, x1 = fx1 >= (double)W ? W - 1 : (long)fx1;
		long y0 = fy0 < 0 ? 0 : (long)fy0, y1 = fy1 >= (double)H ? H - 1 : (long)fy1;
		for (long y = y0; y <= y1; y++)
			memset(mask + (size_t)y * (size_t)W + (size_t)x0, 1, (size_t)(x1 - x0 + 1));
	}
	return true;
}
