/*
 * Light accounting of the environment-matte term on a mirror sphere that
 * sees only the back monitor (issue 14, tests: "a mirror sphere seeing only
 * the back monitor"): an analytic model on the simulated rig, every
 * viewpoint's back matte holding, per covered pixel, the one lobe where its
 * centre ray's mirror reflection meets the monitor's plane, on it or within
 * the fit's margin of it (amplitude alpha: a perfect mirror; the whole
 * Gaussian's, as the fit, which models the monitor's edges, returns it, so
 * the renderer keeps the part on the monitor, lobe_table.h), and, on the
 * edge band, the straight-through light, 1 - alpha at the point the centre
 * ray meets the monitor past the sphere (the fit takes the edge band's whole
 * response, workers/em_run.h; the renderer gives it up to its own (1 - alpha)
 * background term, lobe_table.c), no light images, no bottom mattes. Rendered in a smooth
 * map, the back part of the render (alpha C'' of the back mattes) must match
 * the truth's back part, alpha E(r) over the pixels whose eye ray's
 * reflection r meets the back monitor and 0 elsewhere, at a captured view
 * (the matte as measured) and at a novel one (reflective lobes carried with
 * the mirror ray, render.h); the other terms are 0.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "lib/rig.h"
#include "render/coverage.h"
#include "render/envmap.h"
#include "render/relight_mirror.h"
#include "render/render.h"
#include "tests/sim/geom.h"
#include "workers/pca.h"
#include "workers/em_format.h"

#define NPOS 8
#define W 64
#define H 48

static const struct vec3 C0 = { 0, 0, 45 };
static const double R0 = 40;

/* The sphere's first hit along o + t d (unit d): point and outward normal. */
static bool hit_sphere(struct vec3 o, struct vec3 d, struct vec3 *x, struct vec3 *n)
{
	struct geom_shape s;
	struct geom_hit h;
	geom_sphere(&s, C0, R0);
	if (!geom_intersect(&s, o, d, 0, INFINITY, true, &h))
		return false;
	*x = v3_madd(o, d, h.t);
	*n = v3_norm(v3_sub(*x, C0));
	return true;
}

/*
 * Where direction r from x meets the plane of monitor (o, u, v, pitch, w x h
 * px): pixel (a, b); false if not within `margin` times its size of it.
 */
static bool on_monitor(struct vec3 o, struct vec3 u, struct vec3 v, double pitch, double w, double h,
		       double margin, struct vec3 x, struct vec3 r, double *a, double *b)
{
	struct vec3 nm = v3_cross(u, v);
	double den = v3_dot(r, nm);
	if (fabs(den) < 1e-12)
		return false;
	double t = v3_dot(v3_sub(o, x), nm) / den;
	if (!(t > 0))
		return false;
	struct vec3 q = v3_sub(v3_madd(x, r, t), o);
	*a = v3_dot(q, u) / pitch;
	*b = v3_dot(q, v) / pitch;
	return *a >= -margin * w && *a <= (1 + margin) * w && *b >= -margin * h && *b <= (1 + margin) * h;
}

static struct rnd_model model;

static int setup(void)
{
	struct vt_err err = { "" };
	if (rig_load("etc/rig-sim.json", &model.rig, &err))
		return -1;
	model.view = calloc(NPOS * model.rig.n_cameras, sizeof(struct rnd_view));
	if (!model.view)
		return -1;
	for (int p = 0; p < NPOS; p++)
		for (size_t c = 0; c < model.rig.n_cameras; c++) {
			struct rnd_view *v = &model.view[model.n_views++];
			struct rig_camera cam = model.rig.cam[c];
			rig_camera_resize(&cam, W, H, NULL);
			memset(cam.dist, 0, sizeof(cam.dist));
			v->pos = p;
			v->camera = (int)c;
			v->turntable_deg = 360.0 / NPOS * p;
			hull_camera_to_object(&cam, v->turntable_deg, &v->cam);
			rnd_view_set_monitors(&model.rig, v);
			if (img_alloc(&v->alpha, W, H, 2, NULL) || img_alloc(&v->em, W, H, EM_CHANNELS, NULL))
				return -1;
			for (size_t y = 0; y < H; y++)
				for (size_t x = 0; x < W; x++) {
					int hits = 0;
					struct vec3 o, d, X, N;
					for (int k = 0; k < 16; k++) {
						rig_camera_ray(&v->cam, (double)x + (k % 4 + 0.5) / 4,
							       (double)y + (k / 4 + 0.5) / 4, &o, &d);
						hits += hit_sphere(o, d, &X, &N);
					}
					float a = (float)hits / 16.0f;
					img_px(&v->alpha, x, y)[0] = a;
					img_px(&v->alpha, x, y)[1] = a > 0.05f;
					struct em_fit f = { 0 };
					double mu, mv;
					rig_camera_ray(&v->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
					if (a > 0.05f && hit_sphere(o, d, &X, &N) &&
					    on_monitor(v->mon_origin, v->mon_u, v->mon_v, v->mon_pitch_mm, v->mon_w_px,
						       v->mon_h_px, 0.25, X, v3_reflect(d, N), &mu, &mv)) {
						f.count = 1;
						f.lobe[0] = (struct em_lobe){ { a, a, a }, mu, mv, 0.5, 0.5, 0 };
					}
					/* the edge band's straight-through light, as the fit holds it */
					double du, dv, b = 1 - a;
					if (a > 0.05f && a < 1 &&
					    on_monitor(v->mon_origin, v->mon_u, v->mon_v, v->mon_pitch_mm, v->mon_w_px,
						       v->mon_h_px, 0, o, d, &du, &dv)) {
						if (f.count && hypot(f.lobe[0].u - du, f.lobe[0].v - dv) < 2)
							for (int ch = 0; ch < 3; ch++)
								f.lobe[0].a[ch] += b;
						else
							f.lobe[f.count++] = (struct em_lobe){ { b, b, b }, du, dv, 0.5, 0.5, 0 };
					}
					em_pack(&f, img_px(&v->em, x, y));
				}
		}
	model.relit_tt_deg = NAN;
	struct hull_opts ho;
	hull_opts_default(&ho);
	ho.resolution = 96;
	if (rnd_model_build_hull(&model, &ho, &err)) {
		printf("  setup: %s\n", err.msg);
		return -1;
	}
	return 0;
}

/* A smooth map: E(d) = 0.2 + 0.8 (0.5 + 0.5 d.x) in R, ... d.y in G, ... d.z in B (lab frame). */
static double env_value(struct vec3 d, int c)
{
	double s = c == 0 ? d.x : c == 1 ? d.y : d.z;
	return 0.2 + 0.8 * (0.5 + 0.5 * s);
}

static int smooth_env(struct env_map *env)
{
	struct vt_image img;
	if (img_alloc(&img, 256, 128, 3, NULL))
		return -1;
	for (size_t y = 0; y < 128; y++)
		for (size_t x = 0; x < 256; x++) {
			double az = ((double)x + 0.5) / 256 * 2 * VT_PI - VT_PI;
			double po = ((double)y + 0.5) / 128 * VT_PI;
			struct vec3 d = v3(sin(po) * cos(az), sin(po) * sin(az), cos(po));
			for (int c = 0; c < 3; c++)
				img_px(&img, x, y)[c] = (float)env_value(d, c);
		}
	int rc = env_init(env, &img, NULL);
	img_free(&img);
	return rc;
}

/*
 * The render of camera lab (lab frame, object at tt_deg) against the truth's
 * back part, over the pixels where either has light from the back monitor
 * (*n): mean truth, mean render (its back term), mean |difference|, and the
 * largest of the other terms.
 */
static void account(const struct env_map *env, const struct rig_camera *lab, double tt_deg, double *truth,
		    double *rend, double *mad, double *other, size_t *n)
{
	struct rnd_opts o;
	struct vt_image out = { 0 }, al = { 0 }, terms = { 0 };
	struct vt_err err = { "" };
	rnd_opts_default(&o);
	o.term_out = &terms;
	*truth = *rend = *mad = *other = 0;
	*n = 0;
	if (rnd_render(&model, env, lab, tt_deg, &o, &out, &al, NULL, &err)) {
		printf("  render: %s\n", err.msg);
		return;
	}
	struct mat3 to_obj = m3_rot_z(-tt_deg * VT_PI / 180), to_lab = m3_rot_z(tt_deg * VT_PI / 180);
	const struct rnd_view *v0 = &model.view[0]; /* the back monitor is fixed in the lab */
	struct mat3 v0_lab = m3_rot_z(v0->turntable_deg * VT_PI / 180);
	struct vec3 mo = m3_apply(&v0_lab, v0->mon_origin), mu = m3_apply(&v0_lab, v0->mon_u),
		    mv = m3_apply(&v0_lab, v0->mon_v);
	for (size_t y = 0; y < lab->height; y++)
		for (size_t x = 0; x < lab->width; x++) {
			/* the truth's back part: 16 rays a pixel, those whose reflection meets the monitor */
			double tv[3] = { 0, 0, 0 };
			for (int k = 0; k < 16; k++) {
				struct vec3 ok, dk, X, N, r;
				double a, b;
				rig_camera_ray(lab, (double)x + (k % 4 + 0.5) / 4, (double)y + (k / 4 + 0.5) / 4, &ok, &dk);
				if (!hit_sphere(m3_apply(&to_obj, ok), m3_apply(&to_obj, dk), &X, &N))
					continue;
				r = m3_apply(&to_lab, v3_reflect(m3_apply(&to_obj, dk), N));
				if (on_monitor(mo, mu, mv, v0->mon_pitch_mm, v0->mon_w_px, v0->mon_h_px, 0,
					       m3_apply(&to_lab, X), r, &a, &b))
					for (int c = 0; c < 3; c++)
						tv[c] += env_value(r, c) / 16;
			}
			const float *t = img_px(&terms, x, y);
			bool any = false;
			for (int c = 0; c < 3; c++) {
				double rv = t[3 * RND_OUT_EM_BACK + c];
				any = any || tv[c] > 0 || rv > 0;
				*truth += tv[c];
				*rend += rv;
				*mad += fabs(rv - tv[c]);
				*other = fmax(*other, fabs(t[3 * RND_OUT_EM_BOTTOM + c]) + fabs(t[3 * RND_OUT_REFLECT + c]));
			}
			*n += any;
		}
	if (*n) {
		*truth /= 3.0 * (double)*n;
		*rend /= 3.0 * (double)*n;
		*mad /= 3.0 * (double)*n;
	}
	img_free(&out);
	img_free(&al);
	img_free(&terms);
}

static void test_mirror_back(void)
{
	struct env_map env;
	if (smooth_env(&env)) {
		CHECK(0);
		return;
	}
	/*
	 * Captured: camera 2 at position 1, at the mattes' size; novel: camera 2
	 * with the object half-way between positions 1 and 2, at twice the size.
	 * The back monitor is behind the sphere, so its reflection is a rim a
	 * pixel or two wide, where the hull's outline and the sphere's differ by
	 * about that: the part's energy is held to a bound, the pixels' error
	 * more loosely.
	 */
	struct rig_camera cap = model.rig.cam[2], nov = model.rig.cam[2];
	rig_camera_resize(&cap, W, H, NULL);
	rig_camera_resize(&nov, 2 * W, 2 * H, NULL);
	memset(cap.dist, 0, sizeof(cap.dist));
	memset(nov.dist, 0, sizeof(nov.dist));
	const struct { const char *name; const struct rig_camera *cam; double tt; } cs[2] = {
		{ "captured c2 p1", &cap, 360.0 / NPOS }, { "novel c2 at 1.5 positions", &nov, 1.5 * 360.0 / NPOS } };
	for (int k = 0; k < 2; k++) {
		double truth, rend, mad, other;
		size_t n;
		account(&env, cs[k].cam, cs[k].tt, &truth, &rend, &mad, &other, &n);
		printf("  %s: %zu px, back part truth %.4f, render %.4f (%.3f), mean |diff| %.4f; other terms <= %.2g\n",
		       cs[k].name, n, truth, rend, truth > 0 ? rend / truth : 0, mad, other);
		CHECK(n > 40);
		CHECK(truth > 0.05);
		CHECK_NEAR(rend / truth, 1, k == 0 ? 0.05 : 0.08); /* without the carry: novel 1.144 */
		if (k == 0) /* novel: the rims of hull and sphere apart by a pixel at twice the size */
			CHECK(mad < 0.5 * truth);
		CHECK(other < 1e-9);
	}
	env_free(&env);
}

/*
 * The light arc's part of a glass-like mirror (render/relight_mirror.h;
 * issue 14, "a mirror sphere seeing only Omega_l"): every view gets the arc's
 * light images of a Fresnel mirror of index 1.5 (4 lamps x 11 rotations of
 * 24 deg; a pixel shows a lamp where its reflection meets the lamp's sphere),
 * so that most of its pixels see no lamp (relight_smoothness marks them
 * silent). Over the pixels whose reflection lies well inside Omega_l and
 * that no lamp lit, the render's C' must hold the truth's alpha F(cos i)
 * E(r), at a captured and a novel view; with the term off (mirror_eta 0) it
 * holds little there (the lamp-lit neighbours' eq. 6, blended in at a novel
 * view).
 */
#define MR_ROT 11
#define MR_ETA 1.5

static bool lamp_hit(const struct rig *rig, size_t l, double rot, double tt, struct vec3 x, struct vec3 r)
{
	struct mat3 to_obj = m3_rot_z(-tt * VT_PI / 180);
	struct vec3 p = v3_sub(m3_apply(&to_obj, rig_light_position(rig, l, rot)), x);
	double t = v3_dot(p, r);
	return t > 0 && v3_len(v3_sub(p, v3_scale(r, t))) < rig->light[l].radius_mm;
}

static int mirror_light_images(void)
{
	size_t nl = model.rig.n_lights, n = nl * MR_ROT;
	struct vt_image *li = calloc(n, sizeof(*li));
	int *light = calloc(n, sizeof(int));
	double *rot = calloc(n, sizeof(double));
	int rc = li && light && rot ? 0 : -1;
	for (size_t j = 0; j < n; j++) {
		light[j] = (int)(j % nl);
		rot[j] = 24.0 * (double)(j / nl);
	}
	for (size_t v = 0; !rc && v < model.n_views; v++) {
		struct rnd_view *vw = &model.view[v];
		for (size_t j = 0; !rc && j < n; j++)
			rc = img_alloc(&li[j], W, H, 3, NULL);
		for (size_t y = 0; !rc && y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int k = 0; k < 16; k++) {
					struct vec3 o, d, X, N;
					rig_camera_ray(&vw->cam, (double)x + (k % 4 + 0.5) / 4, (double)y + (k / 4 + 0.5) / 4,
						       &o, &d);
					d = v3_norm(d);
					if (!hit_sphere(o, d, &X, &N))
						continue;
					struct vec3 r = v3_reflect(d, N);
					double f = rmirror_fresnel(-v3_dot(d, N), MR_ETA);
					for (size_t j = 0; j < n; j++)
						if (lamp_hit(&model.rig, (size_t)light[j], rot[j], vw->turntable_deg, X, r))
							for (int c = 0; c < 3; c++)
								img_px(&li[j], x, y)[c] +=
									(float)(f * model.rig.light[light[j]].radiance[c] / 16);
				}
		struct pca_opts po;
		pca_opts_default(&po);
		struct vt_err err = { "" };
		if (!rc && (rc = pca_fit(li, n, light, rot, NULL, &po, &vw->pca, &err)))
			printf("  pca_fit: %s\n", err.msg);
		vw->has_pca = !rc;
		img_free(&vw->smooth);
		for (size_t j = 0; j < n; j++)
			img_free(&li[j]);
	}
	free(li);
	free(light);
	free(rot);
	return rc;
}

/* Whether r and the directions 8 deg around it are all in Omega_l. */
static bool deep_in_lights(const struct cov *cv, struct vec3 r)
{
	struct vec3 a = fabs(r.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0);
	struct vec3 e1 = v3_norm(v3_cross(a, r)), e2 = v3_cross(r, e1);
	if (cov_classify(cv, r) != COV_LIGHTS)
		return false;
	for (int k = 0; k < 4; k++) {
		double an = k * VT_PI / 2, s = sin(8 * VT_PI / 180), c = cos(8 * VT_PI / 180);
		struct vec3 t = v3_add(v3_scale(e1, cos(an)), v3_scale(e2, sin(an)));
		if (cov_classify(cv, v3_norm(v3_add(v3_scale(r, c), v3_scale(t, s)))) != COV_LIGHTS)
			return false;
	}
	return true;
}

/* Over the judged pixels: the truth's alpha F E(r), C' with the term and without (means), and *n. */
static void mirror_account(const struct env_map *env, const struct rig_camera *lab, double tt, double *truth,
			   double *on, double *off, size_t *n)
{
	struct rnd_opts o;
	struct vt_image out = { 0 }, t_on = { 0 }, t_off = { 0 };
	struct vt_err err = { "" };
	struct cov cv;
	size_t nl = model.rig.n_lights, nj = nl * MR_ROT;
	int light[64];
	double rot[64];
	*truth = *on = *off = 0;
	*n = 0;
	for (size_t j = 0; j < nj && j < 64; j++) {
		light[j] = (int)(j % nl);
		rot[j] = 24.0 * (double)(j / nl);
	}
	if (nj > 64 || cov_init(&model.rig, tt, NULL, light, rot, nj, &cv, &err))
		return;
	rnd_opts_default(&o);
	o.fill_tol = 0;
	o.term_out = &t_on;
	bool ok = !rnd_render(&model, env, lab, tt, &o, &out, NULL, NULL, &err);
	img_free(&out);
	o.term_out = &t_off;
	o.mirror_eta = 0;
	ok = ok && !rnd_render(&model, env, lab, tt, &o, &out, NULL, NULL, &err);
	img_free(&out);
	if (!ok)
		printf("  render: %s\n", err.msg);
	struct mat3 to_obj = m3_rot_z(-tt * VT_PI / 180), to_lab = m3_rot_z(tt * VT_PI / 180);
	for (size_t y = 0; ok && y < lab->height; y++)
		for (size_t x = 0; x < lab->width; x++) {
			double tv[3] = { 0, 0, 0 };
			bool judged = true;
			int hits = 0;
			for (int k = 0; k < 16 && judged; k++) {
				struct vec3 ok_, dk, X, N;
				rig_camera_ray(lab, (double)x + (k % 4 + 0.5) / 4, (double)y + (k / 4 + 0.5) / 4, &ok_, &dk);
				dk = v3_norm(m3_apply(&to_obj, dk));
				if (!hit_sphere(m3_apply(&to_obj, ok_), dk, &X, &N))
					continue;
				hits++;
				struct vec3 r = v3_reflect(dk, N);
				judged = deep_in_lights(&cv, m3_apply(&to_lab, r));
				/* no lamp near the reflection at any rotation: a silent pixel in every view */
				for (size_t j = 0; judged && j < nj; j++) {
					struct vec3 p = v3_norm(v3_sub(m3_apply(&to_obj, rig_light_position(&model.rig, (size_t)light[j], rot[j])), X));
					judged = v3_dot(p, r) < cos(4 * VT_PI / 180);
				}
				double f = rmirror_fresnel(-v3_dot(dk, N), MR_ETA);
				for (int c = 0; c < 3; c++)
					tv[c] += f * env_value(m3_apply(&to_lab, r), c) / 16;
			}
			if (!judged || hits < 16)
				continue;
			for (int c = 0; c < 3; c++) {
				*truth += tv[c];
				*on += img_px(&t_on, x, y)[3 * RND_OUT_REFLECT + c];
				*off += img_px(&t_off, x, y)[3 * RND_OUT_REFLECT + c];
			}
			(*n)++;
		}
	if (*n) {
		*truth /= 3.0 * (double)*n;
		*on /= 3.0 * (double)*n;
		*off /= 3.0 * (double)*n;
	}
	cov_free(&cv);
	img_free(&t_on);
	img_free(&t_off);
}

/* Fresnel: ((eta - 1) / (eta + 1))^2 at normal incidence, 1 at grazing, rising between; 0 for eta 1. */
static void test_fresnel(void)
{
	for (double eta = 1.33; eta < 2.5; eta += 0.4) {
		double r0 = (eta - 1) / (eta + 1), prev = 0;
		CHECK_NEAR(rmirror_fresnel(1, eta), r0 * r0, 1e-12);
		CHECK_NEAR(rmirror_fresnel(0, eta), 1, 1e-12);
		for (double ci = 1; ci >= 0; ci -= 0.05) {
			double f = rmirror_fresnel(ci, eta);
			CHECK(f >= prev - 1e-12);
			prev = f;
		}
		/* Brewster's angle: the p part vanishes, the mean is half the s part */
		double cb = cos(atan(eta)), st = sin(atan(eta)) / eta, ct = sqrt(1 - st * st);
		double rs = (cb - eta * ct) / (cb + eta * ct);
		CHECK_NEAR(rmirror_fresnel(cb, eta), 0.5 * rs * rs, 1e-12);
	}
	CHECK_NEAR(rmirror_fresnel(0.7, 1), 0, 1e-15);
	CHECK_NEAR(rmirror_fresnel(2, 1.5), rmirror_fresnel(1, 1.5), 0); /* clamped */
}

static void test_mirror_lights(void)
{
	struct env_map env;
	if (smooth_env(&env) || mirror_light_images()) {
		CHECK(0);
		return;
	}
	/* the captured viewpoint at twice its size (the eye on its camera: that view alone) */
	struct rig_camera cap = model.rig.cam[4], nov = model.rig.cam[4];
	rig_camera_resize(&cap, 2 * W, 2 * H, NULL);
	rig_camera_resize(&nov, 2 * W, 2 * H, NULL);
	memset(cap.dist, 0, sizeof(cap.dist));
	memset(nov.dist, 0, sizeof(nov.dist));
	const struct { const char *name; const struct rig_camera *cam; double tt; } cs[2] = {
		{ "captured c4 p1", &cap, 360.0 / NPOS }, { "novel c4 at 1.5 positions", &nov, 1.5 * 360.0 / NPOS } };
	for (int k = 0; k < 2; k++) {
		double truth, on, off;
		size_t n;
		mirror_account(&env, cs[k].cam, cs[k].tt, &truth, &on, &off, &n);
		printf("  %s: %zu px reflecting Omega_l between the lamps: truth %.4f, C' %.4f (%.3f), without the "
		       "term %.4f\n", cs[k].name, n, truth, on, truth > 0 ? on / truth : 0, off);
		CHECK(n > 20);
		CHECK(truth > 0.01);
		CHECK_NEAR(on / truth, 1, 0.15);
		CHECK(off < 0.25 * truth); /* novel: eq. 6 of lamp-lit neighbours blended in */
	}
	env_free(&env);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	if (setup()) {
		printf("FAIL test_render_mirror/setup\n");
		return 1;
	}
	RUN(test_mirror_back);
	RUN(test_fresnel);
	RUN(test_mirror_lights);
	rnd_model_free(&model);
	return check_done();
}
