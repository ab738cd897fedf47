/*
 * bench_exit — how far a transmissive lobe's direction, as the renderer
 * takes it, is from where its light really goes (issue 14: render/lobe_exit.h).
 * For every second pixel of every second row of the spool's views (every
 * --stride-th position), the simulator's path of the pixel's centre ray
 * through the object, refracting at every interface (trace_path), is
 * followed to a monitor; its last segment is the truth. The renderer's lobe
 * table (rnd_model_floor_lobes) holds the pixel's fitted lobes; the one whose
 * centre is nearest the path's monitor point (within 3 of its sigmas and
 * 2 px) is the path's. Its direction is taken as paper §6.2 does, from the
 * pixel's hull point P to the lobe's centre, and as the renderer does, from
 * its exit point when it has one. Per monitor: the paths, the share of them
 * with an exit point, and the angle to the truth's segment (mean, median,
 * 90th percentile, degrees) both ways. Then the widths: the RMS angle of the
 * last segments of 4 x 4 rays over the pixel to the centre ray's (the
 * spread of the pixel's light, which the lobe's Gaussian stands for), the
 * lobe's sqrt(s_major^2 + s_minor^2) as the renderer takes it, and their
 * difference (render/lobe_exit.h rnd_exit_widths).
 *
 *   build/bench/bench_exit --spool DIR --scene NAME [--stride N (3)]
 *
 * NAME: tests/sim/scenes/NAME.json, the spool's scene (bench_render's spools:
 * build/bench/render-spools/NAME-...). Without arguments (make bench) it says
 * it needs them and exits 0.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/error.h"
#include "render/lobe_table.h"
#include "render/model.h"
#include "render/raycast.h"
#include "render/render.h"
#include "tests/sim/scene.h"
#include "tests/sim/trace.h"

#define DEG (VT_PI / 180.0)

static double angle_deg(struct vec3 a, struct vec3 b)
{
	return atan2(v3_len(v3_cross(a, b)), v3_dot(a, b)) / DEG;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

struct errs {
	double *v;
	size_t n, cap;
};

static int errs_add(struct errs *e, double x)
{
	if (e->n == e->cap) {
		size_t cap = e->cap ? 2 * e->cap : 4096;
		double *v = realloc(e->v, cap * sizeof(double));
		if (!v)
			return -1;
		e->v = v;
		e->cap = cap;
	}
	e->v[e->n++] = x;
	return 0;
}

/* "mean | median | p90" of e (sorted in place). */
static void errs_print(struct errs *e)
{
	double s = 0;
	for (size_t i = 0; i < e->n; i++)
		s += e->v[i];
	qsort(e->v, e->n, sizeof(double), cmp_double);
	if (!e->n)
		printf(" - | - | - |");
	else
		printf(" %.2f | %.2f | %.2f |", s / (double)e->n, e->v[e->n / 2], e->v[e->n * 9 / 10]);
}

/* The table lobe of pixel (x, y) nearest monitor point mt (object frame), or NULL. */
static const struct rnd_lobe *path_lobe(const struct rnd_view *v, int mon, size_t x, size_t y, struct vec3 mt)
{
	const struct rnd_lobe_table *t = &v->lobes[mon];
	struct mon_frame fr;
	if (!t->first || x >= t->w || y >= t->h)
		return NULL;
	view_frame(v, mon, &fr);
	const struct rnd_lobe *best = NULL;
	double bd = INFINITY;
	size_t i = y * t->w + x;
	for (uint32_t k = t->first[i]; k < t->first[i + 1]; k++) {
		const struct rnd_lobe *l = &t->lobe[k];
		double d = v3_len(v3_sub(v3(l->m0[0], l->m0[1], l->m0[2]), mt)) / fr.pitch;
		double s = v3_len(v3(l->e1[0], l->e1[1], l->e1[2])) / fr.pitch;
		if (d < bd && d <= fmax(3 * s, 2))
			bd = d, best = l;
	}
	return best;
}

/*
 * The spread of the light's last segments over pixel (x, y): the RMS angle
 * (deg) to dt of the segments of SUB x SUB rays through the pixel that end on
 * the same monitor (end), or -1 when fewer than half of them do.
 */
static double path_spread(const struct trace_world *w, const struct rnd_view *v, const struct mat3 *to_lab,
			  const struct mat3 *to_obj, size_t x, size_t y, int end, struct vec3 dt)
{
	enum { SUB = 4 };
	double s2 = 0;
	int n = 0;
	for (int j = 0; j < SUB; j++)
		for (int i = 0; i < SUB; i++) {
			struct vec3 o, d;
			struct trace_vertex tv[32];
			rig_camera_ray(&v->cam, (double)x + (i + 0.5) / SUB, (double)y + (j + 0.5) / SUB, &o, &d);
			int nv = trace_path(w, m3_apply(to_lab, o), m3_apply(to_lab, v3_norm(d)), 0, tv, 32);
			if (nv < 3 || tv[nv - 1].end != end)
				continue;
			double a = angle_deg(m3_apply(to_obj, tv[nv - 2].dir), dt);
			s2 += a * a;
			n++;
		}
	return 2 * n >= SUB * SUB ? sqrt(s2 / n) : -1;
}

int main(int argc, char **argv)
{
	const char *spool = NULL, *name = NULL;
	int stride = 3;
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--spool") && i + 1 < argc)
			spool = argv[++i];
		else if (!strcmp(argv[i], "--scene") && i + 1 < argc)
			name = argv[++i];
		else if (!strcmp(argv[i], "--stride") && i + 1 < argc)
			stride = atoi(argv[++i]);
		else {
			fprintf(stderr, "usage: bench_exit --spool DIR --scene NAME [--stride N]\n");
			return 2;
		}
	}
	if (!spool || !name) {
		printf("skip bench_exit: needs --spool DIR --scene NAME (a diagnostic, README)\n");
		return 0;
	}
	if (stride < 1)
		stride = 1;
	struct vt_err err = { "" };
	struct rnd_model m;
	struct scene *sc = NULL;
	char path[1024];
	snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", name);
	if (rnd_model_load_views(spool, &m, &err) || rnd_model_build_hull(&m, NULL, &err)) {
		printf("FAIL bench_exit: %s\n", err.msg);
		return 1;
	}
	if (scene_load(path, &sc, &err)) {
		printf("FAIL bench_exit: %s\n", err.msg);
		rnd_model_free(&m);
		return 1;
	}
	rnd_model_floor_lobes(&m, 0);
	struct errs e_p[2] = { 0 }, e_q[2] = { 0 }, w_true[2] = { 0 }, w_lobe[2] = { 0 }, w_err[2] = { 0 };
	size_t n_q[2] = { 0 };
	int rc = 0;
	for (size_t vi = 0; vi < m.n_views && !rc; vi++) {
		const struct rnd_view *v = &m.view[vi];
		if (v->pos % stride)
			continue;
		struct trace_setup ts = { .scene = sc, .rig = &m.rig, .turntable_deg = v->turntable_deg };
		struct trace_world *w;
		if (trace_world_new(&ts, &w, &err)) {
			printf("FAIL bench_exit: %s\n", err.msg);
			rc = 1;
			break;
		}
		struct mat3 to_lab = m3_rot_z(v->turntable_deg * DEG), to_obj = m3_rot_z(-v->turntable_deg * DEG);
		for (size_t y = 0; y < v->cam.height; y += 2)
			for (size_t x = 0; x < v->cam.width; x += 2) {
				struct vec3 o, d;
				struct ray_hit h;
				struct trace_vertex tv[32];
				rig_camera_ray(&v->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
				d = v3_norm(d);
				if (!ray_cast(&m.hull, m.grid, o, d, &h))
					continue;
				int nv = trace_path(w, m3_apply(&to_lab, o), m3_apply(&to_lab, d), 0, tv, 32);
				if (nv < 3 || (tv[nv - 1].end != TRACE_BACK && tv[nv - 1].end != TRACE_BOTTOM))
					continue;
				int mon = tv[nv - 1].end == TRACE_BOTTOM ? RIG_BOTTOM : RIG_BACK;
				struct vec3 mt = m3_apply(&to_obj, tv[nv - 1].p), dt = m3_apply(&to_obj, tv[nv - 2].dir);
				const struct rnd_lobe *l = path_lobe(v, mon, x, y, mt);
				if (!l)
					continue;
				struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]), from = h.p;
				if (!isnan(l->q[0])) {
					from = v3(l->q[0], l->q[1], l->q[2]);
					n_q[mon]++;
				}
				if (errs_add(&e_p[mon], angle_deg(v3_sub(m0, h.p), dt)) ||
				    errs_add(&e_q[mon], angle_deg(v3_sub(m0, from), dt)))
					rc = 1;
				double wt = path_spread(w, v, &to_lab, &to_obj, x, y, tv[nv - 1].end, dt);
				if (wt >= 0) {
					struct vec3 c = v3_sub(m0, from);
					double sa = angle_deg(c, v3_sub(v3_add(m0, v3(l->e1[0], l->e1[1], l->e1[2])), from));
					double sb = angle_deg(c, v3_sub(v3_add(m0, v3(l->e2[0], l->e2[1], l->e2[2])), from));
					double wl = sqrt(sa * sa + sb * sb);
					if (errs_add(&w_true[mon], wt) || errs_add(&w_lobe[mon], wl) ||
					    errs_add(&w_err[mon], fabs(wl - wt)))
						rc = 1;
				}
			}
		trace_world_free(w);
	}
	printf("bench_exit: %s, %s: transmissive lobes' directions against the true paths' last segments (deg), "
	       "views of every %d-th position, every 2nd pixel\n\n"
	       "| monitor | paths | with an exit point | from P: mean | median | p90 | renderer: mean | median | p90 |\n"
	       "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
	       name, spool, stride);
	for (int mon = 0; mon < 2; mon++) {
		printf("| %s | %zu | %.2f |", mon == RIG_BOTTOM ? "bottom" : "back", e_p[mon].n,
		       e_p[mon].n ? (double)n_q[mon] / (double)e_p[mon].n : 0.0);
		errs_print(&e_p[mon]);
		errs_print(&e_q[mon]);
		printf("\n");
		free(e_p[mon].v);
		free(e_q[mon].v);
	}
	printf("\nwidths: the RMS angle of the light's last segments over the pixel (4 x 4 rays) to its centre "
	       "ray's, against the renderer's lobe (sqrt(s_major^2 + s_minor^2) from where it takes the direction), "
	       "and the difference of the two, deg\n\n"
	       "| monitor | pixels | truth: mean | median | p90 | lobe: mean | median | p90 | difference: mean | median | p90 |\n"
	       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
	for (int mon = 0; mon < 2; mon++) {
		printf("| %s | %zu |", mon == RIG_BOTTOM ? "bottom" : "back", w_true[mon].n);
		errs_print(&w_true[mon]);
		errs_print(&w_lobe[mon]);
		errs_print(&w_err[mon]);
		printf("\n");
		free(w_true[mon].v);
		free(w_lobe[mon].v);
		free(w_err[mon].v);
	}
	if (rc)
		printf("FAIL bench_exit: out of memory\n");
	scene_free(sc);
	rnd_model_free(&m);
	return rc;
}
