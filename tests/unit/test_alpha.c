/*
 * Unit tests of workers/alpha: Smith–Blinn least squares on synthetic
 * viewpoints (a disc of glass with antialiased edges in front of three
 * sinusoid backdrops), hole filling of thin glass, the final matte rules.
 */
#include "tests/unit/check.h"

#include <math.h>

#include "lib/rng.h"
#include "workers/alpha.h"

#define W 96
#define H 80

static double sinus(double x, double y, int k)
{
	static const double lam[3] = { 37, 61, 97 }, dx[3] = { 1, 0.6, 0 }, dy[3] = { 0, 0.8, 1 },
			    ph[3] = { 0, 1.0472, 2.0944 };
	return 0.5 + 0.5 * sin(2 * M_PI * (x * dx[k] + y * dy[k]) / lam[k] + ph[k]);
}

/* True coverage of a disc (cx, cy, r) by 8x8 supersampling. */
static double coverage(size_t x, size_t y, double cx, double cy, double r)
{
	int in = 0;
	for (int q = 0; q < 64; q++) {
		double px = x + ((q & 7) + 0.5) / 8, py = y + ((q >> 3) + 0.5) / 8;
		in += (px - cx) * (px - cx) + (py - cy) * (py - cy) < r * r;
	}
	return in / 64.0;
}

static struct vt_image obs[3], ref[3], truth;

/*
 * Object: a glass ball; inside, it refracts like a lens (the backdrop seen
 * inverted and magnified 1.7x about the centre, scaled 0.8) and reflects a
 * little (0.03); a 3x3 patch at (30, 40) is thin glass that maps straight through.
 */
static void make_scene_(double noise, bool saturate, bool glass)
{
	struct rng r;
	rng_seed(&r, 5);
	img_alloc(&truth, W, H, 1, NULL);
	for (int k = 0; k < 3; k++) {
		img_alloc(&obs[k], W, H, 3, NULL);
		img_alloc(&ref[k], W, H, 3, NULL);
	}
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double a = coverage(x, y, 48, 40, 25);
			bool thin = x >= 30 && x < 33 && y >= 39 && y < 42;
			truth.data[y * W + x] = (float)a;
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					double B = sinus(x + 0.5, y + 0.5, k) * (0.8 + 0.1 * c);
					double Bs = sinus(48 - 1.7 * (x + 0.5 - 48), 40 - 1.7 * (y + 0.5 - 40), k) *
						    (0.8 + 0.1 * c);
					double inner = glass ? 0.8 * Bs + 0.03 : 0.2 + 0.05 * c;
					double C = thin && glass ? B : (1 - a) * B + a * inner;
					ref[k].data[3 * (y * W + x) + c] = (float)(B + noise * rng_normal(&r));
					obs[k].data[3 * (y * W + x) + c] = (float)(C + noise * rng_normal(&r));
				}
		}
	if (saturate)
		for (int k = 0; k < 3; k++)
			obs[k].data[3 * (40 * W + 50)] = INFINITY;
}

static void make_scene(double noise, bool saturate)
{
	make_scene_(noise, saturate, true);
}

static void free_scene(void)
{
	img_free(&truth);
	for (int k = 0; k < 3; k++) {
		img_free(&obs[k]);
		img_free(&ref[k]);
	}
}

static bool all_finite(const struct vt_image *im)
{
	for (size_t i = 0; i < img_count(im); i++)
		if (!isfinite(im->data[i]))
			return false;
	return true;
}

/* An opaque disc: Smith–Blinn is exact, edge alpha = coverage. */
static void test_opaque_disc(void)
{
	struct alpha_result res;
	struct vt_err err = { "" };
	make_scene_(0.002, false, false);
	CHECK_OK(alpha_fit(obs, ref, 3, NULL, &res, &err));
	double iou = alpha_iou(&res.alpha, 1, &truth, 0, 0.05);
	double se = 0;
	size_t ne = 0;
	for (size_t p = 0; p < W * H; p++) {
		float t = truth.data[p];
		if (t > 0.05f && t < 0.95f) {
			double d = res.alpha.data[2 * p] - t;
			se += d * d;
			ne++;
		}
	}
	printf("  opaque disc: IoU %.4f, edge alpha RMS %.4f over %zu pixels\n", iou,
	       sqrt(se / ne), ne);
	CHECK(iou >= 0.99);
	CHECK(ne > 50 && sqrt(se / ne) < 0.05); /* the paper's rule sets alpha 1 one pixel in */
	CHECK(res.alpha.data[2 * (40 * W + 48)] == 1.0f);
	CHECK_NEAR(res.fg.data[3 * (40 * W + 48)], 0.2, 0.01);
	CHECK(res.alpha.data[2 * (2 * W + 2)] == 0.0f);
	CHECK(all_finite(&res.alpha) && all_finite(&res.fg));
	alpha_result_free(&res);
	free_scene();
}

/* A glass ball (refracting like a lens) with a thin-glass hole. */
static void test_glass_ball_holes(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	struct vt_err err = { "" };
	alpha_opts_default(&o);
	make_scene(0.002, false);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, &err));
	double iou = alpha_iou(&res.alpha, 1, &truth, 0, 0.05);
	printf("  glass ball: IoU %.4f, filled %zu\n", iou, res.n_filled);
	CHECK(iou >= 0.98);
	/* the thin-glass patch maps straight through (raw alpha 0) but is filled */
	for (size_t y = 39; y < 42; y++)
		for (size_t x = 30; x < 33; x++) {
			CHECK(res.raw.data[y * W + x] < 0.05f);
			CHECK(res.alpha.data[2 * (y * W + x) + 1] == 1.0f);
		}
	CHECK(res.alpha.data[2 * (40 * W + 31)] == 1.0f);
	CHECK(res.n_filled >= 9);
	CHECK(res.alpha.data[2 * (2 * W + 2)] == 0.0f);
	CHECK(all_finite(&res.alpha) && all_finite(&res.fg));
	alpha_result_free(&res);
	/* no filling: the hole stays */
	o.n_e = 0;
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, &err));
	CHECK(res.alpha.data[2 * (40 * W + 31) + 1] == 0.0f);
	CHECK(res.n_filled == 0);
	alpha_result_free(&res);
	free_scene();
}

static void test_saturated(void)
{
	struct alpha_result res;
	make_scene(0, true);
	CHECK_OK(alpha_fit(obs, ref, 3, NULL, &res, NULL));
	CHECK(res.raw.data[40 * W + 50] == 1.0f);
	CHECK(all_finite(&res.alpha) && all_finite(&res.fg) && all_finite(&res.raw));
	alpha_result_free(&res);
	free_scene();
}

static void test_errors(void)
{
	struct alpha_result res;
	struct vt_err err = { "" };
	make_scene(0, false);
	CHECK(alpha_fit(obs, ref, 1, NULL, &res, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "at least 2") != NULL);
	struct vt_image small;
	img_alloc(&small, W / 2, H, 3, NULL);
	struct vt_image o2[2] = { obs[0], small };
	CHECK(alpha_fit(o2, ref, 2, NULL, &res, &err) == -VT_EFORMAT);
	img_free(&small);
	free_scene();
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_opaque_disc);
	RUN(test_glass_ball_holes);
	RUN(test_saturated);
	RUN(test_errors);
	return check_done();
}
