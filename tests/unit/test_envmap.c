/*
 * render/envmap: the lookups the renderer's speed work rewrote (issue 14,
 * deliverable 5) against their definitions, on a map of random texels with
 * one bright "sun" texel, in random directions and at the poles and the
 * longitude seam: env_dir_uv (a polynomial atan2) against the simulator's
 * trace_envmap_uv (libm's atan2 and acos) within 4.1e-8 rad, env_lookup
 * against truth_envmap_lookup within 1e-6 of the map's peak, env_gauss against the anisotropic tap sum of envmap.h written out
 * here tap by tap with env_lookup_level (to 1e-12 of the map's peak), and
 * env_lookup_run (uv on lines along a camera's row) against env_lookup
 * within what its tolerance allows, on rows across the seam and the poles.
 */
#include "tests/unit/check.h"

#include "lib/rng.h"
#include "render/envmap.h"
#include "tests/sim/trace.h"
#include "tests/sim/truth.h"

static struct vt_image img;
static struct env_map map;

static int make_map(void)
{
	struct vt_err err = { "" };
	if (img_alloc(&img, 64, 32, 3, &err))
		return -1;
	struct rng r;
	rng_seed(&r, 14);
	for (size_t i = 0; i < img_count(&img); i++)
		img.data[i] = (float)rng_uniform(&r);
	float *sun = img_px(&img, 40, 9);
	sun[0] = sun[1] = sun[2] = 5000;
	return env_init(&map, &img, &err);
}

/* envmap.h's lobe as a sum of taps, each a trilinear lookup (the definition env_gauss implements). */
static void gauss_ref(const struct env_lobe *g, double rgb[3])
{
	double texel = VT_PI / (double)map.level[0].height;
	double smin = fmax(0, g->sigma_minor), smaj = fmax(smin, g->sigma_major);
	double level = smin > 0 ? log2(fmax(1e-12, 2 * smin / texel)) : 0;
	double extra = smaj * smaj - smin * smin;
	int n = 1;
	if (extra > (0.25 * texel) * (0.25 * texel))
		n = (int)fmin(ENV_MAX_TAPS, fmax(3, 2 * ceil(0.5 * smaj / fmax(smin, 0.5 * texel)) + 1));
	double a = n > 1 ? sqrt(3.0 * (n - 1) / (n + 1) * extra) : 0;
	struct vec3 c = v3_norm(g->centre), mj = v3_norm(g->major);
	rgb[0] = rgb[1] = rgb[2] = 0;
	for (int k = 0; k < n; k++) {
		double o = n > 1 ? a * (2.0 * k / (n - 1) - 1) : 0, t[3];
		env_lookup_level(&map, v3_add(v3_scale(c, cos(o)), v3_scale(mj, sin(o))), level, t);
		for (int ch = 0; ch < 3; ch++)
			rgb[ch] += t[ch] / n;
	}
}

/* Directions: the poles, the seam (azimuth +-pi, y = +-0), then random ones. */
static struct vec3 test_dir(struct rng *r, int i)
{
	static const double fixed[][3] = { { 0, 0, 1 },     { 0, 0, -1 },     { -1, 0, 0 },
					   { -1, -0.0, 0 }, { -1, 1e-12, 0.3 }, { -1, -1e-12, -0.3 },
					   { 1e-9, 0, 1 },  { 0, -1e-9, -1 } };
	if (i < (int)(sizeof(fixed) / sizeof(fixed[0])))
		return v3(fixed[i][0], fixed[i][1], fixed[i][2]);
	double z = 2 * rng_uniform(r) - 1, ph = 2 * VT_PI * rng_uniform(r), s = sqrt(fmax(0, 1 - z * z));
	return v3(s * cos(ph), s * sin(ph), z);
}

static void test_uv_is_truth(void)
{
	struct rng r;
	rng_seed(&r, 3);
	double worst_u = 0, worst_v = 0;
	for (int i = 0; i < 200000; i++) {
		struct vec3 d = test_dir(&r, i);
		double fu, fv, tu, tv;
		if (i % 2)
			d = v3_scale(d, 1e-3 + 1e3 * rng_uniform(&r)); /* any length */
		CHECK(env_dir_uv(d, &fu, &fv));
		trace_envmap_uv(d, &tu, &tv);
		double du = fabs(fu - tu);
		worst_u = fmax(worst_u, fmin(du, 1 - du)); /* the seam: 0 and 1 are one longitude */
		worst_v = fmax(worst_v, fabs(fv - tv));
		CHECK(fu >= 0 && fu <= 1 && fv >= 0 && fv <= 1);
	}
	/* the seam and the poles on the same side as libm's atan2 (its signed zeros) */
	double fu, fv, tu, tv;
	const double seam[][3] = { { -1, 0, 0 }, { -1, -0.0, 0 }, { -0.0, 0, 1 }, { -0.0, -0.0, -1 }, { 0, -0.0, 1 } };
	for (int i = 0; i < 5; i++) {
		struct vec3 d = v3(seam[i][0], seam[i][1], seam[i][2]);
		env_dir_uv(d, &fu, &fv);
		trace_envmap_uv(d, &tu, &tv);
		CHECK(fu == tu && fv == tv);
	}
	CHECK(!env_dir_uv(v3(0, 0, 0), &fu, &fv));
	CHECK(!env_dir_uv(v3(NAN, 0, 1), &fu, &fv));
	CHECK(!env_dir_uv(v3(INFINITY, 0, 1), &fu, &fv));
	CHECK(worst_u * 2 * VT_PI <= 4.1e-8);
	CHECK(worst_v * VT_PI <= 4.1e-8);
	printf("  env_dir_uv against trace_envmap_uv: largest angle difference %.3g rad (u), %.3g rad (v)\n",
	       worst_u * 2 * VT_PI, worst_v * VT_PI);
}

static void test_lookup_is_truth(void)
{
	struct rng r;
	rng_seed(&r, 1);
	double worst = 0;
	for (int i = 0; i < 2000; i++) {
		struct vec3 d = test_dir(&r, i);
		double a[3], b[3];
		env_lookup(&map, d, a);
		truth_envmap_lookup(&img, d, b);
		for (int c = 0; c < 3; c++)
			worst = fmax(worst, fabs(a[c] - b[c]));
	}
	CHECK(worst <= 1e-6 * 5000);
	printf("  env_lookup against truth_envmap_lookup: largest difference %.3g (map peak 5000)\n", worst);
}

static void test_gauss_is_tap_sum(void)
{
	struct rng r;
	rng_seed(&r, 2);
	double worst = 0;
	int multi = 0;
	for (int i = 0; i < 3000; i++) {
		struct vec3 c = test_dir(&r, i % 500), b1, b2;
		v3_basis(c, &b1, &b2);
		double th = 2 * VT_PI * rng_uniform(&r);
		struct env_lobe g = { .centre = c,
				      .major = v3_add(v3_scale(b1, cos(th)), v3_scale(b2, sin(th))),
				      .sigma_minor = 0.3 * pow(rng_uniform(&r), 2) };
		g.sigma_major = g.sigma_minor * (1 + 8 * rng_uniform(&r)) + (i % 3 ? 0 : 0.05);
		double a[3], e[3];
		env_gauss(&map, &g, a);
		gauss_ref(&g, e);
		for (int k = 0; k < 3; k++)
			worst = fmax(worst, fabs(a[k] - e[k]));
		multi += g.sigma_major > 2 * g.sigma_minor;
	}
	CHECK(multi > 1000); /* most lobes take several taps */
	CHECK(worst <= 1e-12 * 5000);
	printf("  env_gauss against the tap sum: largest difference %.3g (map peak 5000)\n", worst);
}

/*
 * A row of n directions of a pinhole camera looking along f (right r, up u,
 * horizontal field fov, the row at height v of the image plane).
 */
static void camera_row(struct vec3 f, struct vec3 r, struct vec3 u, double fov, double v, size_t n,
		       struct vec3 *dir)
{
	double t = tan(0.5 * fov);
	for (size_t i = 0; i < n; i++) {
		double x = (2 * ((double)i + 0.5) / (double)n - 1) * t;
		dir[i] = v3_norm(v3_add(f, v3_add(v3_scale(r, x), v3_scale(u, v * t))));
	}
}

/*
 * The largest excess of |env_lookup_run - env_lookup| over what a uv error
 * of tol texels allows (3 tol times the texel range of the 4 x 4 block
 * around the direction: a bilinear lookup moves by at most the 2 x 2 range
 * per texel in u and in v), over rows of cameras in random poses and rows
 * across the longitude seam and past the poles; > 0 fails.
 */
static double run_excess(double tol, double bound_tol, int *seam_rows)
{
	struct rng r;
	rng_seed(&r, 21);
	enum { N = 512 };
	static struct vec3 dir[N];
	static float out[3 * N];
	double excess = -INFINITY;
	*seam_rows = 0;
	for (int k = 0; k < 300; k++) {
		struct vec3 f = k % 3 == 0 ? v3(-1, 0.02 * (rng_uniform(&r) - 0.5), 0.6 * (rng_uniform(&r) - 0.5))
				: k % 3 == 1 ? v3(0.05 * (rng_uniform(&r) - 0.5), 0.05 * (rng_uniform(&r) - 0.5), k % 2 ? 1 : -1)
					     : test_dir(&r, 100);
		f = v3_norm(f);
		struct vec3 b1, b2;
		v3_basis(f, &b1, &b2);
		double th = 2 * VT_PI * rng_uniform(&r), fov = 0.3 + 1.2 * rng_uniform(&r);
		struct vec3 rr = v3_add(v3_scale(b1, cos(th)), v3_scale(b2, sin(th))), uu = v3_cross(rr, f);
		camera_row(f, rr, uu, fov, 2 * rng_uniform(&r) - 1, N, dir);
		env_lookup_run(&map, dir, N, tol, out, 3);
		bool seam = false;
		for (size_t i = 0; i < N; i++) {
			double a[3], fu, fv;
			env_lookup(&map, dir[i], a);
			env_dir_uv(dir[i], &fu, &fv);
			if (i > 0) {
				double pu, pv;
				env_dir_uv(dir[i - 1], &pu, &pv);
				seam |= fabs(fu - pu) > 0.5;
			}
			long W = (long)map.level[0].width, H = (long)map.level[0].height;
			long x0 = (long)floor(fu * (double)W - 0.5), y0 = (long)floor(fv * (double)H - 0.5);
			double lo = INFINITY, hi = -INFINITY;
			for (long y = y0 - 1; y <= y0 + 2; y++)
				for (long x = x0 - 1; x <= x0 + 2; x++) {
					long xx = ((x % W) + W) % W, yy = y < 0 ? 0 : y >= H ? H - 1 : y;
					for (int c = 0; c < 3; c++) {
						double t = img_px(&map.level[0], (size_t)xx, (size_t)yy)[c];
						lo = fmin(lo, t), hi = fmax(hi, t);
					}
				}
			for (int c = 0; c < 3; c++)
				excess = fmax(excess, fabs(out[3 * i + c] - a[c]) - (3 * bound_tol * (hi - lo) + 1e-6 * fabs(a[c])));
		}
		*seam_rows += seam;
	}
	return excess;
}

static void test_lookup_run(void)
{
	int seam_rows;
	/* tol 0: every direction its own lookup, as env_lookup (float rounding) */
	CHECK(run_excess(0, 0, &seam_rows) <= 0);
	double e = run_excess(0.01, 0.01, &seam_rows);
	printf("  env_lookup_run (tol 0.01 texel) against env_lookup: largest excess over the bound %.3g, "
	       "%d rows across the seam\n", e, seam_rows);
	CHECK(e <= 0);
	CHECK(seam_rows >= 50);
	/* the test can fail: every span taken on its line whatever its midpoint (the seam, the poles) */
	CHECK(run_excess(1e9, 0.01, &seam_rows) > 0);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	if (make_map()) {
		printf("FAIL test_envmap: cannot build the map\n");
		return 1;
	}
	RUN(test_uv_is_truth);
	RUN(test_lookup_is_truth);
	RUN(test_gauss_is_tap_sum);
	RUN(test_lookup_run);
	env_free(&map);
	img_free(&img);
	return check_done();
}
