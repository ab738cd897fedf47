/*
 * Unit tests of workers/alpha: Smith–Blinn least squares on synthetic
 * viewpoints (a disc of glass with antialiased edges in front of three
 * sinusoid backdrops), hole filling of thin glass, the final matte rules.
 */
#include "tests/unit/check.h"

#include <math.h>

#include <sys/stat.h>

#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/rng.h"
#include "workers/alpha_hole.h"
#include "workers/alpha_run.h"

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
/*
 * Opaque-disc extras: a 6x6 "handle" hole at (56..61, 37..42) through which
 * the backdrop is seen unchanged (truth 0: a real hole, like a mug's handle),
 * and an 8x8 patch of thin glass at (36..43, 36..43) that maps almost
 * straight through (the backdrop shifted 1.5 px: refraction by a thin wall).
 */
static bool handle_px(size_t x, size_t y)
{
	return x >= 56 && x < 62 && y >= 37 && y < 43;
}
static bool thin_px(size_t x, size_t y)
{
	return x >= 36 && x < 44 && y >= 36 && y < 44;
}

static void make_scene_x(double noise, bool saturate, bool glass, bool extras)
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
			if (extras && handle_px(x, y))
				a = 0;
			truth.data[y * W + x] = (float)a;
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					double B = sinus(x + 0.5, y + 0.5, k) * (0.8 + 0.1 * c);
					double Bs = sinus(48 - 1.7 * (x + 0.5 - 48), 40 - 1.7 * (y + 0.5 - 40), k) *
						    (0.8 + 0.1 * c);
					double inner = glass ? 0.8 * Bs + 0.03 : 0.2 + 0.05 * c;
					if (extras && thin_px(x, y))
						inner = sinus(x + 2.0, y + 0.5, k) * (0.8 + 0.1 * c);
					double C = thin && glass ? B : (1 - a) * B + a * inner;
					ref[k].data[3 * (y * W + x) + c] = (float)(B + noise * rng_normal(&r));
					obs[k].data[3 * (y * W + x) + c] = (float)(C + noise * rng_normal(&r));
				}
		}
	if (saturate)
		for (int k = 0; k < 3; k++)
			obs[k].data[3 * (40 * W + 50)] = INFINITY;
}

static void make_scene_(double noise, bool saturate, bool glass)
{
	make_scene_x(noise, saturate, glass, false);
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

/* The three backdrop pairs (obs, ref) and their variances vo, vr, W x H RGB. */
static void var_scene_alloc(struct vt_image *vo, struct vt_image *vr)
{
	for (int k = 0; k < 3; k++) {
		img_alloc(&obs[k], W, H, 3, NULL);
		img_alloc(&ref[k], W, H, 3, NULL);
		img_alloc(&vo[k], W, H, 3, NULL);
		img_alloc(&vr[k], W, H, 3, NULL);
	}
}

static void var_scene_free(struct vt_image *vo, struct vt_image *vr)
{
	for (int k = 0; k < 3; k++) {
		img_free(&vo[k]);
		img_free(&vr[k]);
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

/*
 * A real hole (the handle) stays open and thin glass is filled, by the
 * evidence of the backdrop seen through them, whatever their size: the
 * handle (36 px) and the glass (64 px) are both above the size rule here.
 */
static void test_handle_and_thin_glass(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	struct vt_err err = { "" };
	alpha_opts_default(&o);
	make_scene_x(0.002, false, false, true);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, &err));
	double iou = alpha_iou(&res.alpha, 1, &truth, 0, 0.05);
	size_t open = 0, glass = 0;
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			open += handle_px(x, y) && res.alpha.data[2 * (y * W + x) + 1] == 0.0f;
			glass += thin_px(x, y) && res.alpha.data[2 * (y * W + x) + 1] == 1.0f;
		}
	printf("  handle + thin glass: IoU %.4f, handle open %zu/36, glass filled %zu/64 "
	       "(n_e %zu, noise %.4f, %zu filled for evidence)\n",
	       iou, open, glass, res.n_e, res.noise, res.n_glass);
	CHECK(res.n_e < 36);
	CHECK(open == 36);  /* the handle stays a hole */
	CHECK(glass == 64); /* the thin glass does not */
	CHECK(res.n_glass > 0);
	CHECK(iou >= 0.99);
	CHECK(all_finite(&res.alpha) && all_finite(&res.fg));
	alpha_result_free(&res);
	/* the size rule alone fills the handle too (why it cannot be the whole rule) */
	o.n_e = 100;
	o.diff_k = 0;
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, &err));
	CHECK(res.alpha.data[2 * (40 * W + 58) + 1] == 1.0f);
	alpha_result_free(&res);
	free_scene();
}

/* Blank a rectangle inside the disc in every image: nothing behind it (no
 * monitor), the object seen there dark (it refracts the monitors away). */
static void blank_rect(size_t x0, size_t y0, size_t w, size_t h, double noise)
{
	struct rng r;
	rng_seed(&r, 9);
	for (size_t y = y0; y < y0 + h; y++)
		for (size_t x = x0; x < x0 + w; x++)
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					ref[k].data[3 * (y * W + x) + c] = (float)(noise * rng_normal(&r));
					obs[k].data[3 * (y * W + x) + c] = (float)(noise * rng_normal(&r));
				}
}

static size_t count_s(const struct alpha_result *res, size_t x0, size_t y0, size_t w, size_t h)
{
	size_t n = 0;
	for (size_t y = y0; y < y0 + h; y++)
		for (size_t x = x0; x < x0 + w; x++)
			n += res->alpha.data[2 * (y * W + x) + 1] == 1.0f;
	return n;
}

/*
 * A hole with no backdrop behind any pixel (an upper camera looking past both
 * monitors into a glass's bowl): nothing is seen through it, so it is filled
 * below n_e at the 640x480 scale, although above the area-scaled n_e; the
 * handle, seen through, stays open; a blind region of n_e or more stays too.
 */
static void test_blind_hole(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	struct vt_err err = { "" };
	alpha_opts_default(&o);
	make_scene_x(0.002, false, false, true);
	blank_rect(44, 20, 6, 4, 0.002);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, &err));
	size_t filled = count_s(&res, 44, 20, 6, 4), open = 36 - count_s(&res, 56, 37, 6, 6);
	printf("  blind hole: %zu/24 filled (n_e %zu, %zu blind), handle open %zu/36\n", filled,
	       res.n_e, res.n_blind, open);
	CHECK(res.n_e < 24);
	CHECK(filled == 24);
	CHECK(res.n_blind == 24);
	CHECK(open == 36);
	CHECK(all_finite(&res.alpha) && all_finite(&res.fg));
	alpha_result_free(&res);
	free_scene();
	/* 8 x 8 = 64 blind pixels, not below ALPHA_N_E_REF: left open */
	make_scene_x(0.002, false, false, true);
	blank_rect(44, 17, 8, 8, 0.002);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, &err));
	CHECK(count_s(&res, 45, 18, 6, 6) == 0);
	CHECK(res.n_blind == 0);
	alpha_result_free(&res);
	free_scene();
}

/*
 * Specks: isolated islands of background alpha noise are dropped below a
 * size that scales with the image (at least ALPHA_N_SPECK_REF pixels); the
 * object (far larger) stays.
 */
static void test_specks(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	alpha_opts_default(&o);
	CHECK(alpha_n_speck(&o, 160, 120) == ALPHA_N_SPECK_REF);
	CHECK(alpha_n_speck(&o, 640, 480) == ALPHA_N_SPECK_REF);
	CHECK(alpha_n_speck(&o, 1280, 960) == 4 * ALPHA_N_SPECK_REF);
	CHECK(alpha_n_e(&o, 640, 480) == ALPHA_N_E_REF);
	CHECK(alpha_n_e(&o, 160, 120) == (ALPHA_N_E_REF + 15) / 16);
	o.n_e = 7;
	CHECK(alpha_n_e(&o, 1280, 960) == 7);
	alpha_opts_default(&o);
	make_scene_(0.002, false, false);
	/* islands of 1, 2 and 6 pixels of an opaque dark speck outside the disc */
	static const size_t isl[][2] = { { 5, 5 }, { 90, 8 }, { 91, 8 }, { 8, 70 }, { 9, 70 },
					 { 10, 70 }, { 8, 71 }, { 9, 71 }, { 10, 71 } };
	for (size_t i = 0; i < sizeof(isl) / sizeof(isl[0]); i++)
		for (int k = 0; k < 3; k++)
			for (int c = 0; c < 3; c++)
				obs[k].data[3 * (isl[i][1] * W + isl[i][0]) + c] = 0.1f;
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	for (size_t i = 0; i < sizeof(isl) / sizeof(isl[0]); i++)
		CHECK(res.alpha.data[2 * (isl[i][1] * W + isl[i][0]) + 1] == 0.0f);
	CHECK(res.n_removed >= 9);
	CHECK(res.alpha.data[2 * (40 * W + 48) + 1] == 1.0f);
	alpha_result_free(&res);
	o.n_speck = 0; /* kept when asked */
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	CHECK(res.alpha.data[2 * (5 * W + 5) + 1] == 1.0f);
	CHECK(res.alpha.data[2 * (70 * W + 9) + 1] == 1.0f);
	alpha_result_free(&res);
	free_scene();
}

/* Low-contrast backdrops: where all three sinusoids are nearly equal, the
 * least-squares alpha is noise; it must not enter the silhouette. */
static void test_low_contrast(void)
{
	struct alpha_result res;
	make_scene_(0.002, false, false);
	/* a 4x4 patch outside the disc where the backdrops hardly vary, with
	 * reference noise that makes its least-squares alpha large */
	struct rng r;
	rng_seed(&r, 9);
	for (size_t y = 4; y < 8; y++)
		for (size_t x = 80; x < 84; x++)
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					float v = 0.97f - 0.004f * (float)k;
					obs[k].data[3 * (y * W + x) + c] = v + 0.002f * (float)rng_normal(&r);
					ref[k].data[3 * (y * W + x) + c] = v + 0.002f * (float)rng_normal(&r);
				}
	struct alpha_opts o;
	alpha_opts_default(&o);
	o.n_speck = 0; /* the significance rule alone */
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	size_t in = 0, big = 0;
	for (size_t y = 4; y < 8; y++)
		for (size_t x = 80; x < 84; x++) {
			in += res.alpha.data[2 * (y * W + x) + 1] > 0.5f;
			big += res.raw.data[y * W + x] > 0.05f;
		}
	printf("  low contrast: %zu of 16 with raw alpha > 0.05, %zu in the silhouette\n", big,
	       in);
	CHECK(in == 0);
	CHECK(res.n_insignificant + res.n_flat >= big);
	alpha_result_free(&res);
	free_scene();

	/* the disc's rim at x = 23..25, y = 38..41 in front of a dark, flat
	 * stretch of the backdrop (x = 20..25) shows bright refracted light: the
	 * backdrops cannot resolve alpha there, and the difference decides: the rim
	 * is object, the background beside it (x = 20, 21) is not */
	make_scene_(0.002, false, false);
	for (size_t y = 38; y < 42; y++)
		for (size_t x = 20; x < 26; x++)
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					float B = 0.02f + 0.004f * (float)k;
					ref[k].data[3 * (y * W + x) + c] = B;
					obs[k].data[3 * (y * W + x) + c] = x < 23 ? B : B + 0.4f;
				}
	alpha_opts_default(&o);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	bool rim = true, outside = true;
	for (size_t y = 38; y < 42; y++) {
		rim &= res.alpha.data[2 * (y * W + 24) + 1] == 1.0f &&
		       res.alpha.data[2 * (y * W + 25) + 1] == 1.0f;
		outside &= res.alpha.data[2 * (y * W + 20) + 1] == 0.0f &&
			   res.alpha.data[2 * (y * W + 21) + 1] == 0.0f;
	}
	printf("  dark flat rim: %zu flat pixels decided by the difference\n", res.n_flat);
	CHECK(rim && outside);
	CHECK(res.n_flat >= 24);
	alpha_result_free(&res);
	free_scene();

	/* the same rim in front of the ordinary backdrops, the refracted light
	 * following them (C = B + 0.4): alpha 0 and resolvable, but the pixels
	 * differ plainly and touch the object: they join on evidence */
	make_scene_(0.002, false, false);
	for (size_t y = 38; y < 42; y++)
		for (size_t x = 23; x < 26; x++)
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++)
					obs[k].data[3 * (y * W + x) + c] = ref[k].data[3 * (y * W + x) + c] + 0.4f;
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	bool joined = true;
	for (size_t y = 38; y < 42; y++)
		joined &= res.alpha.data[2 * (y * W + 24) + 1] == 1.0f &&
			  res.alpha.data[2 * (y * W + 23) + 1] == 1.0f &&
			  res.alpha.data[2 * (y * W + 21) + 1] == 0.0f;
	printf("  bright rim: %zu pixels joined on evidence (raw alpha %.3f)\n", res.n_joined,
	       res.raw.data[40 * W + 24]);
	CHECK(res.raw.data[40 * W + 24] < 0.05f);
	CHECK(joined);
	CHECK(res.n_joined >= 8);
	alpha_result_free(&res);
	o.join_k = 0; /* without the rule the rim is lost */
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	CHECK(res.alpha.data[2 * (40 * W + 24) + 1] == 0.0f);
	alpha_result_free(&res);
	free_scene();

	/* the same pixels covered 2 % by a diffuser (frosted glass) that sends the
	 * inverse of the backdrop, noiseless: C = 0.98 B + 0.02 (M - B). The
	 * alteration is plainly above the noise, but less than 2 % coverage of
	 * anything can cause, so the pixels stay outside the silhouette (true
	 * coverage 0.02 < alpha_t); without the bound those altered enough join it */
	make_scene_(0, false, false);
	for (size_t y = 38; y < 42; y++)
		for (size_t x = 23; x < 26; x++)
			for (int c = 0; c < 3; c++) {
				float M = 0;
				for (int k = 0; k < 3; k++)
					M = fmaxf(M, ref[k].data[3 * (y * W + x) + c]);
				for (int k = 0; k < 3; k++) {
					float B = ref[k].data[3 * (y * W + x) + c];
					obs[k].data[3 * (y * W + x) + c] = 0.98f * B + 0.02f * (M - B);
				}
			}
	alpha_opts_default(&o);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	size_t in_cov = 0;
	for (size_t y = 38; y < 42; y++)
		for (size_t x = 23; x < 26; x++)
			in_cov += res.alpha.data[2 * (y * W + x) + 1] > 0.5f;
	alpha_result_free(&res);
	o.join_cov = false;
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	size_t in_nocov = 0;
	for (size_t y = 38; y < 42; y++)
		for (size_t x = 23; x < 26; x++)
			in_nocov += res.alpha.data[2 * (y * W + x) + 1] > 0.5f;
	printf("  2 %% diffuser rim: %zu of 12 in the silhouette with the coverage bound, %zu without\n",
	       in_cov, in_nocov);
	CHECK(in_cov == 0);
	CHECK(in_nocov > 0); /* those whose alteration clears the join threshold */
	alpha_result_free(&res);
	free_scene();
}

/*
 * Saturated samples are left out of the least squares: one channel saturated
 * in every backdrop leaves the other two to fit; a pixel saturated in every
 * sample is opaque; nothing non-finite comes out.
 */
/*
 * A band of 12 rows where the references are 10x noisier (a monitor seen at a
 * grazing angle) crosses the bottom of the disc: with the image's noise the
 * band's random alphas are significant and stick to the object; the local
 * noise map raises the thresholds there only.
 */
static void test_noisy_band(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	struct rng r;
	size_t fp[2];
	double iou[2];
	alpha_opts_default(&o);
	for (int local = 0; local < 2; local++) {
		make_scene_(0.002, false, false);
		rng_seed(&r, 21);
		for (size_t y = 58; y < 70; y++)
			for (size_t x = 0; x < W; x++)
				for (int k = 0; k < 3; k++) {
					float e = (float)(0.02 * rng_normal(&r));
					for (int c = 0; c < 3; c++)
						ref[k].data[3 * (y * W + x) + c] += e;
				}
		o.local_noise = local;
		CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
		fp[local] = 0;
		for (size_t y = 58; y < 70; y++)
			for (size_t x = 0; x < W; x++)
				fp[local] += truth.data[y * W + x] == 0 &&
					     res.alpha.data[2 * (y * W + x) + 1] == 1.0f;
		iou[local] = alpha_iou(&res.alpha, 1, &truth, 0, 0.05);
		alpha_result_free(&res);
		free_scene();
	}
	printf("  noisy band: %zu false object pixels (IoU %.4f) with the image's noise, %zu (IoU "
	       "%.4f) with the local\n", fp[0], iou[0], fp[1], iou[1]);
	CHECK(3 * fp[1] <= fp[0]);
	CHECK(iou[1] > iou[0] && iou[1] >= 0.98);
}

/*
 * Misregistration: below the disc (rows 68..79) each capture sees its backdrop
 * shifted by a random sub-pixel amount (sigma 0.1 px per pixel and backdrop:
 * rig vibration; in scansim, the reference traced with other sub-pixel rays),
 * so |C - B| follows the backdrop's gradient. There the backdrops are steep
 * (wavelength 7 px) and the stray differences give significant-looking
 * alphas; the gradient term of the noise raises the thresholds where the
 * backdrop is steep. With white noise only (the other tests) it finds no
 * gradient term and changes nothing.
 */
static double steep(double x, double y, int k)
{
	static const double dx[3] = { 1, 0.6, -0.8 }, dy[3] = { 0, 0.8, 0.6 }, ph[3] = { 0, 2, 4 };
	return 0.5 + 0.5 * sin(2 * M_PI * (x * dx[k] + y * dy[k]) / 7 + ph[k]);
}

static void test_misregistration(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	struct rng r;
	size_t fp[2];
	double iou[2], c_white;
	alpha_opts_default(&o);
	o.local_noise = false; /* the gradient term alone */
	for (int grad = 0; grad < 2; grad++) {
		make_scene_(0.002, false, false);
		rng_seed(&r, 33);
		for (size_t y = 68; y < H; y++)
			for (size_t x = 0; x < W; x++)
				for (int k = 0; k < 3; k++) {
					double sx = 0.1 * rng_normal(&r), sy = 0.1 * rng_normal(&r);
					for (int c = 0; c < 3; c++) {
						double s = 0.8 + 0.1 * c;
						ref[k].data[3 * (y * W + x) + c] = (float)(steep(x + 0.5, y + 0.5, k) * s);
						obs[k].data[3 * (y * W + x) + c] =
							(float)(steep(x + 0.5 + sx, y + 0.5 + sy, k) * s);
					}
				}
		o.grad_noise = grad;
		CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
		fp[grad] = 0;
		for (size_t y = 68; y < H; y++)
			for (size_t x = 0; x < W; x++)
				fp[grad] += res.alpha.data[2 * (y * W + x) + 1] == 1.0f;
		iou[grad] = alpha_iou(&res.alpha, 1, &truth, 0, 0.05);
		if (grad)
			CHECK(res.grad_c > 0);
		alpha_result_free(&res);
		free_scene();
	}
	/* white noise: no gradient term, the same silhouette as without the rule */
	make_scene_(0.002, false, false);
	alpha_opts_default(&o);
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
	c_white = res.grad_c;
	struct alpha_result off;
	o.grad_noise = false;
	CHECK_OK(alpha_fit(obs, ref, 3, &o, &off, NULL));
	size_t same = 0;
	for (size_t p = 0; p < W * H; p++)
		same += res.alpha.data[2 * p + 1] == off.alpha.data[2 * p + 1];
	alpha_result_free(&res);
	alpha_result_free(&off);
	free_scene();
	printf("  misregistration: %zu false object pixels (IoU %.4f) without the gradient term, "
	       "%zu (IoU %.4f) with it; white noise: c = %.4f, %zu/%d pixels unchanged\n",
	       fp[0], iou[0], fp[1], iou[1], c_white, same, W * H);
	CHECK(3 * fp[1] <= fp[0] && fp[0] >= 10);
	CHECK(iou[1] > iou[0] && iou[1] >= 0.98);
	CHECK(c_white == 0);
	CHECK(same == W * H);
}

/* The silhouette of a clean fit (default options) of the current scene, W x H. */
static void clean_silhouette(float *S)
{
	struct alpha_result res;
	CHECK_OK(alpha_fit(obs, ref, 3, NULL, &res, NULL));
	for (size_t p = 0; p < W * H; p++)
		S[p] = res.alpha.data[2 * p + 1];
	alpha_result_free(&res);
}

/* Pixels with value v in S whose 4-neighbours hold at least lo and at most hi
 * silhouette pixels, none within 3 pixels of another chosen (at most max). */
static size_t pick(const float *S, float v, int lo, int hi, size_t *out, size_t max)
{
	size_t n = 0;
	for (size_t y = 1; y + 1 < H && n < max; y++)
		for (size_t x = 1; x + 1 < W && n < max; x++) {
			size_t p = y * W + x;
			int in = (S[p - 1] == 1.0f) + (S[p + 1] == 1.0f) + (S[p - W] == 1.0f) +
				 (S[p + W] == 1.0f);
			bool near = false;
			for (size_t j = 0; j < n; j++)
				near |= labs((long)(out[j] % W) - (long)x) < 3 &&
					labs((long)(out[j] / W) - (long)y) < 3;
			if (S[p] == v && in >= lo && in <= hi && !near)
				out[n++] = p;
		}
	return n;
}

/*
 * Spurs: stray alphas (0.08 under noise 0.01, under 15 standard errors) on
 * background pixels that touch the disc's silhouette at one 4-neighbour are
 * dropped; a 1-pixel opaque wire sticking out of the disc (its tip also has
 * one neighbour) keeps every pixel: its alpha is 1.
 */
static void test_spurs(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	static float S[W * H];
	size_t spur[16], ns;
	make_scene_(0.01, false, false);
	clean_silhouette(S);
	ns = pick(S, 0.0f, 1, 1, spur, 16);
	size_t m = 0;
	for (size_t i = 0; i < ns; i++) /* none beside the wire */
		if (!(spur[i] % W >= 46 && spur[i] % W <= 50 && spur[i] / W < 16))
			spur[m++] = spur[i];
	ns = m;
	/* the wire: x = 48, y = 2..14, above the disc (its top at y = 15) */
	for (size_t y = 2; y < 15; y++)
		for (int k = 0; k < 3; k++)
			for (int c = 0; c < 3; c++)
				obs[k].data[3 * (y * W + 48) + c] = 0.2f + 0.05f * (float)c;
	for (size_t i = 0; i < ns; i++)
		for (int k = 0; k < 3; k++)
			for (int c = 0; c < 3; c++)
				obs[k].data[3 * spur[i] + c] = 0.92f * obs[k].data[3 * spur[i] + c] + 0.016f;
	alpha_opts_default(&o);
	o.n_speck = 0;
	size_t kept[2], wire[2];
	for (int rule = 0; rule < 2; rule++) {
		o.spur_alpha = rule ? 0.5 : 0;
		CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
		kept[rule] = wire[rule] = 0;
		for (size_t i = 0; i < ns; i++)
			kept[rule] += res.alpha.data[2 * spur[i] + 1] == 1.0f;
		for (size_t y = 2; y < 15; y++)
			wire[rule] += res.alpha.data[2 * (y * W + 48) + 1] == 1.0f;
		if (rule)
			CHECK(res.n_spurs >= kept[0] - kept[1]);
		alpha_result_free(&res);
	}
	free_scene();
	printf("  spurs: %zu of %zu stray pixels in the silhouette without the rule, %zu with it; "
	       "wire %zu/13 and %zu/13\n", kept[0], ns, kept[1], wire[0], wire[1]);
	CHECK(ns >= 8 && kept[0] >= ns / 2);
	CHECK(kept[1] == 0);
	CHECK(wire[0] == 13 && wire[1] == 13);
}

/*
 * Rim pixels: edge pixels of the disc with two or three solid 4-neighbours
 * that map straight through except in one backdrop, altered there by 0.05
 * (25x the noise, above alpha_t x the backdrop's brightest level, 0.045; the
 * mean over backdrops, under 0.02, is below the evidence threshold) join the
 * silhouette; the same alteration on background pixels away from the outline
 * does not, nor an alteration of 0.03 on the rim (15x the noise, but less
 * than 0.05 of coverage can do).
 */
static void test_rim(void)
{
	struct alpha_result res;
	struct alpha_opts o;
	static float S[W * H];
	size_t rim[64], nr = 0, far[] = { 5 * W + 5, 8 * W + 88, 74 * W + 10, 70 * W + 86 };
	size_t in[3], out[3];
	alpha_opts_default(&o);
	for (int run = 0; run < 3; run++) {
		float alt = run < 2 ? 0.05f : 0.03f;
		make_scene_(0.002, false, false);
		clean_silhouette(S);
		nr = pick(S, 1.0f, 2, 3, rim, 64);
		for (size_t i = 0; i < nr + 4; i++) {
			size_t p = i < nr ? rim[i] : far[i - nr];
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++)
					obs[k].data[3 * p + c] = ref[k].data[3 * p + c] + (k == 1 ? alt : 0.0f);
		}
		o.rim_z = run ? 5 : 0;
		CHECK_OK(alpha_fit(obs, ref, 3, &o, &res, NULL));
		in[run] = out[run] = 0;
		for (size_t i = 0; i < nr; i++)
			in[run] += res.alpha.data[2 * rim[i] + 1] == 1.0f;
		for (size_t i = 0; i < 4; i++)
			out[run] += res.alpha.data[2 * far[i] + 1] == 1.0f;
		if (run == 1)
			CHECK(res.n_rim >= in[1] - in[0]);
		alpha_result_free(&res);
		free_scene();
	}
	printf("  rim: %zu of %zu straight-through edge pixels in the silhouette without the rule, "
	       "%zu with it, %zu if altered by 0.03 only; background %zu/4, %zu/4\n", in[0], nr,
	       in[1], in[2], out[0], out[1]);
	CHECK(nr >= 8 && 2 * in[0] <= nr);
	CHECK(in[1] == nr);
	CHECK(2 * in[2] <= nr);
	CHECK(out[0] == 0 && out[1] == 0 && out[2] == 0);
}

static void test_saturated(void)
{
	struct alpha_result res, clean;
	make_scene(0, false);
	CHECK_OK(alpha_fit(obs, ref, 3, NULL, &clean, NULL));
	for (int k = 0; k < 3; k++) {
		obs[k].data[3 * (40 * W + 50)] = INFINITY; /* channel 0 of one pixel */
		for (int c = 0; c < 3; c++)
			obs[k].data[3 * (40 * W + 52) + c] = NAN; /* every sample of another */
	}
	CHECK_OK(alpha_fit(obs, ref, 3, NULL, &res, NULL));
	printf("  one channel saturated: alpha %.4f (clean %.4f)\n", res.raw.data[40 * W + 50],
	       clean.raw.data[40 * W + 50]);
	CHECK_NEAR(res.raw.data[40 * W + 50], clean.raw.data[40 * W + 50], 0.02);
	CHECK(res.raw.data[40 * W + 52] == 1.0f);
	CHECK(all_finite(&res.alpha) && all_finite(&res.fg) && all_finite(&res.raw));
	alpha_result_free(&res);
	alpha_result_free(&clean);
	free_scene();
}

static int write_set(const char *dir, bool with_flags)
{
	static const char *const rgbf[4] = { "R", "G", "B", "flags" };
	struct vt_err err = { "" };
	char path[512];
	int rc = 0;
	FILE *f;
	snprintf(path, sizeof(path), "%s/captures.json", dir);
	if (!(f = fopen(path, "w")))
		return -1;
	fprintf(f, "{\"format\": \"vitrine-capture-set\", \"version\": 1, \"camera\": {\"index\": 0, "
		   "\"width\": %d, \"height\": %d}, \"monitors\": [{\"name\": \"back\", "
		   "\"width_px\": 96, \"height_px\": 80}], \"images\": [",
		W, H);
	for (int k = 0; k < 3; k++)
		fprintf(f, "%s{\"file\": \"b%d.exr\", \"kind\": \"backdrop\", \"monitor\": \"all\", "
			   "\"wavelength_px\": 37, \"direction\": [1, 0], \"colors\": [[0, 0, 0], "
			   "[1, 1, 1]], \"reference\": \"r%d.exr\"}",
			k ? ", " : "", k, k);
	fprintf(f, "]}\n");
	fclose(f);
	for (int k = 0; k < 3 && !rc; k++) {
		struct vt_image four;
		img_alloc(&four, W, H, 4, NULL);
		for (size_t p = 0; p < W * H; p++) {
			for (int c = 0; c < 3; c++)
				four.data[4 * p + c] = obs[k].data[3 * p + c];
			/* backdrop 0 at (5, 5): saturated, its (clipped) value a garbage 4 */
			four.data[4 * p + 3] = k == 0 && p == 5 * W + 5 ? 1.0f : 0.0f;
		}
		for (int c = 0; c < 3; c++)
			four.data[4 * (5 * W + 5) + c] = k == 0 ? 4.0f : four.data[4 * (5 * W + 5) + c];
		snprintf(path, sizeof(path), "%s/b%d.exr", dir, k);
		rc = exrio_write(path, &four, rgbf, NULL, &err);
		if (!rc && !with_flags) { /* the same radiance without the flags channel */
			struct vt_image rgb;
			img_alloc(&rgb, W, H, 3, NULL);
			for (size_t p = 0; p < W * H; p++)
				for (int c = 0; c < 3; c++)
					rgb.data[3 * p + c] = four.data[4 * p + c];
			rc = exrio_write_rgb(path, &rgb, NULL, &err);
			img_free(&rgb);
		}
		img_free(&four);
		snprintf(path, sizeof(path), "%s/r%d.exr", dir, k);
		if (!rc)
			rc = exrio_write_rgb(path, &ref[k], NULL, &err);
	}
	return rc;
}

/* alpha_run leaves out the samples the HDR merge flagged saturated ("flags"). */
static void test_flags_channel(void)
{
	struct capture_set cs;
	struct alpha_result res;
	struct vt_err err = { "" };
	char d1[400], d2[400];
	make_scene(0.002, false);
	snprintf(d1, sizeof(d1), "%s/flags", check_tmpdir());
	snprintf(d2, sizeof(d2), "%s/noflags", check_tmpdir());
	CHECK(!mkdir(d1, 0755) && !mkdir(d2, 0755));
	CHECK_OK(write_set(d1, true));
	CHECK_OK(write_set(d2, false));
	CHECK_OK(cs_load(d1, &cs, &err));
	CHECK_OK(alpha_run(&cs, NULL, &res, &err));
	printf("  flagged sample left out: alpha %.4f, %zu flagged\n", res.raw.data[5 * W + 5],
	       res.n_flagged);
	CHECK(res.n_flagged == 1);
	CHECK(res.raw.data[5 * W + 5] < 0.05f);
	CHECK(res.alpha.data[2 * (5 * W + 5) + 1] == 0.0f);
	CHECK(res.fg.data[3 * (5 * W + 5)] < 0.05f);
	alpha_result_free(&res);
	cs_free(&cs);
	/* without the flags the garbage sample is fitted: the pixel goes wrong */
	CHECK_OK(cs_load(d2, &cs, &err));
	CHECK_OK(alpha_run(&cs, NULL, &res, &err));
	printf("  unflagged: alpha %.4f, F %.3f\n", res.raw.data[5 * W + 5], res.fg.data[3 * (5 * W + 5)]);
	CHECK(res.n_flagged == 0);
	CHECK(res.fg.data[3 * (5 * W + 5)] > 0.5f); /* the garbage lands in F */
	alpha_result_free(&res);
	cs_free(&cs);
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

/*
 * Thresholds from the noise (issue 16): a dim capture (backdrops at a tenth
 * of full scale, sensor noise 1e-4) with, where no monitor is behind (the
 * right half, black), a 10x10 object that sends 0.003 of light: 30 noise
 * sigmas, yet below the absolute floors tuned on the simulator (diff_min
 * 0.005, diff_thr 0.02), so without the variance it is missed; with each
 * image's variance the sensor noise sets the thresholds and it is found,
 * and the noise alone nowhere makes an object. A disc on the backdrop half
 * is found either way.
 */
static void test_thresholds_from_noise(void)
{
	struct vt_image vo[3], vr[3];
	struct rng r;
	const double sigma = 1e-4;
	rng_seed(&r, 41);
	var_scene_alloc(vo, vr);
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			bool blob = x >= 70 && x < 80 && y >= 30 && y < 40;
			double a = coverage(x, y, 24, 40, 12);
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					size_t i = (y * W + x) * 3 + (size_t)c;
					double B = x < W / 2 ? 0.1 * sinus(x + 0.5, y + 0.5, k) : 0;
					double C = (1 - a) * B + a * 0.02 + (blob ? 0.003 : 0);
					ref[k].data[i] = (float)(B + sigma * rng_normal(&r));
					obs[k].data[i] = (float)(C + sigma * rng_normal(&r));
					vo[k].data[i] = vr[k].data[i] = (float)(sigma * sigma);
				}
		}
	struct alpha_result res;
	struct vt_err err = { "" };
	for (int with = 0; with < 2; with++) {
		CHECK_OK(with ? alpha_fit_var(obs, ref, vo, vr, 3, NULL, &res, &err)
			      : alpha_fit(obs, ref, 3, NULL, &res, &err));
		size_t blob = count_s(&res, 70, 30, 10, 10), disc = count_s(&res, 12, 28, 24, 24);
		size_t other = res.n_object - blob - disc;
		printf("  %s: object %zu (blob %zu of 100, disc box %zu, elsewhere %zu), noise %.3g\n",
		       with ? "with the variance" : "without", res.n_object, blob, disc, other,
		       res.noise);
		CHECK(res.from_variance == (bool)with);
		CHECK(disc > 420 && disc < 530); /* pi 12^2 = 452, pi 13^2 = 531 with the rim */
		CHECK(other == 0);
		if (with)
			CHECK(blob == 100);
		alpha_result_free(&res);
	}
	/* a variance image of the wrong size is a named error */
	img_free(&vr[2]);
	img_alloc(&vr[2], W, H - 1, 3, NULL);
	CHECK(alpha_fit_var(obs, ref, vo, vr, 3, NULL, &res, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "variance") != NULL);
	var_scene_free(vo, vr);
	free_scene();
}

/*
 * Edge pixels at the threshold, with the sensor's noise (issue 16): a ring
 * of pixels around an opaque disc covered 5.5 % (alpha_t is 5 %), measured
 * under noise sigma 0.003 (alpha's standard error ~0.012 there). A
 * significant alpha within a standard error below alpha_t counts, so more
 * than 82 % of the ring is kept (86 %; alpha_t alone keeps the draws above
 * 5 %: 77 %); the noise alone still makes no object elsewhere.
 */
static void test_edge_at_threshold(void)
{
	struct vt_image vo[3], vr[3];
	struct rng r;
	const double sigma = 0.003;
	rng_seed(&r, 43);
	var_scene_alloc(vo, vr);
	unsigned char *ring = calloc(W * H, 1);
	size_t n_ring = 0;
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double a = coverage(x, y, 48, 40, 20) > 0.5 ? 1 : 0;
			if (a == 0 && coverage(x, y, 48, 40, 21.5) > 0)
				a = 0.055, ring[y * W + x] = 1, n_ring++;
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					size_t i = (y * W + x) * 3 + (size_t)c;
					double B = sinus(x + 0.5, y + 0.5, k) * (0.8 + 0.1 * c);
					double C = (1 - a) * B + a * 0.2;
					ref[k].data[i] = (float)(B + sigma * rng_normal(&r));
					obs[k].data[i] = (float)(C + sigma * rng_normal(&r));
					vo[k].data[i] = vr[k].data[i] = (float)(sigma * sigma);
				}
		}
	struct alpha_result res;
	struct vt_err err = { "" };
	CHECK_OK(alpha_fit_var(obs, ref, vo, vr, 3, NULL, &res, &err));
	size_t kept = 0, other = 0;
	for (size_t p = 0; p < W * H; p++) {
		bool in = res.alpha.data[2 * p + 1] > 0.5f;
		kept += in && ring[p];
		other += in && !ring[p] && res.alpha.data[2 * p] < 1.0f &&
			 coverage(p % W, p / W, 48, 40, 20) == 0;
	}
	double m1 = 0, m2 = 0;
	for (size_t p = 0; p < W * H; p++)
		if (ring[p])
			m1 += res.raw.data[p], m2 += res.raw.data[p] * res.raw.data[p];
	m1 /= (double)n_ring;
	printf("  ring %zu of %zu kept (measured alpha %.4f +- %.4f), %zu outside the ring and "
	       "the disc, noise %.3g\n",
	       kept, n_ring, m1, sqrt(m2 / (double)n_ring - m1 * m1), other, res.noise);
	CHECK(kept > 0.82 * (double)n_ring);
	CHECK(other == 0);
	alpha_result_free(&res);
	var_scene_free(vo, vr);
	free(ring);
	free_scene();
}

/*
 * The hole test's noise (alpha_hole.h): regions of 7 pixels seen through
 * unchanged, each pixel's D the mean |C - B| of m = 18 Gaussian samples of
 * a noise whose mean |C - B| is NL, give z-scores of unit variance (within
 * 10 %, 4000 regions) and none above 5; the same regions with each pixel's
 * difference raised to 3 NL (a wine glass's stem) are far above it.
 */
static void test_hole_noise_z(void)
{
	struct rng r;
	rng_seed(&r, 61);
	const size_t n_reg = 4000, npx = 7, m = 18;
	double s1 = 0, s2 = 0, zmax = -INFINITY;
	for (size_t i = 0; i < n_reg; i++) {
		struct alpha_hole_sum sum = { 0, 0 };
		for (size_t j = 0; j < npx; j++) {
			double sigma = 0.001 * (1 + (double)(j % 3)), nl = sigma * sqrt(2 / M_PI), d = 0;
			for (size_t k = 0; k < m; k++)
				d += fabs(sigma * rng_normal(&r));
			alpha_hole_add(&sum, d / (double)m, nl, m);
		}
		double z = alpha_hole_z(&sum);
		s1 += z, s2 += z * z, zmax = fmax(zmax, z);
	}
	double mean = s1 / (double)n_reg, var = s2 / (double)n_reg - mean * mean;
	struct alpha_hole_sum glass = { 0, 0 };
	for (size_t j = 0; j < npx; j++)
		alpha_hole_add(&glass, 3e-3, 1e-3, m);
	printf("  see-through regions: z mean %.3f, variance %.3f, max %.2f; at 3 NL: z %.1f\n", mean,
	       var, zmax, alpha_hole_z(&glass));
	CHECK(fabs(mean) < 0.1);
	CHECK(var > 0.9 && var < 1.1);
	CHECK(zmax < 5);
	CHECK(alpha_hole_z(&glass) > 25);
	/* no samples add nothing; an excess without variance is infinite */
	struct alpha_hole_sum e = { 0, 0 };
	alpha_hole_add(&e, 1, 0.1, 0);
	CHECK(alpha_hole_z(&e) == 0);
	alpha_hole_add(&e, 1, 0, 9);
	CHECK(alpha_hole_z(&e) == INFINITY);
}

/*
 * Thin glass inside an opaque disc that alters the backdrop only a little
 * (it adds a reflection of 2 NL: mean |C - B| 2.2 NL, below the per-pixel
 * rule's 4 NL), 8 x 8 pixels, and a real 6 x 6 hole beside it (the handle).
 * With each image's variance and hole_z 5 (opt-in) the glass is filled for
 * its summed evidence and the handle stays open; without the variance, or
 * with hole_z 0 (the default), the glass stays a hole (the per-pixel rule).
 */
static void test_weak_glass_hole(void)
{
	struct vt_image vo[3], vr[3];
	struct rng r;
	const double sigma = 0.002, refl = 2 * sqrt(2 / M_PI) * sqrt(2) * sigma;
	rng_seed(&r, 47);
	img_alloc(&truth, W, H, 1, NULL);
	var_scene_alloc(vo, vr);
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double a = handle_px(x, y) || thin_px(x, y) ? 0 : coverage(x, y, 48, 40, 25);
			for (int k = 0; k < 3; k++)
				for (int c = 0; c < 3; c++) {
					size_t i = (y * W + x) * 3 + (size_t)c;
					double B = sinus(x + 0.5, y + 0.5, k) * (0.8 + 0.1 * c);
					double C = (1 - a) * B + a * (0.2 + 0.05 * c) + (thin_px(x, y) ? refl : 0);
					ref[k].data[i] = (float)(B + sigma * rng_normal(&r));
					obs[k].data[i] = (float)(C + sigma * rng_normal(&r));
					vo[k].data[i] = vr[k].data[i] = (float)(sigma * sigma);
				}
		}
	struct alpha_opts o;
	alpha_opts_default(&o);
	struct alpha_result res;
	struct vt_err err = { "" };
	for (int run = 0; run < 3; run++) { /* with the variance; without; hole_z 0 */
		o.hole_z = run == 2 ? 0 : 5;
		CHECK_OK(run == 1 ? alpha_fit(obs, ref, 3, &o, &res, &err)
				  : alpha_fit_var(obs, ref, vo, vr, 3, &o, &res, &err));
		size_t open = 0, glass = 0;
		double d = 0;
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++) {
				open += handle_px(x, y) && res.alpha.data[2 * (y * W + x) + 1] == 0.0f;
				glass += thin_px(x, y) && res.alpha.data[2 * (y * W + x) + 1] == 1.0f;
			}
		for (size_t k = 0; k < 3; k++)
			for (int c = 0; c < 3; c++)
				d += fabs(obs[k].data[3 * (40 * W + 40) + c] - ref[k].data[3 * (40 * W + 40) + c]);
		printf("  %s: glass filled %zu/64, handle open %zu/36 (|C - B| at (40, 40) %.2f x the "
		       "noise %.3g, %zu filled for evidence)\n",
		       run == 0 ? "with the variance" : run == 1 ? "without" : "with, hole_z 0", glass,
		       open, d / 9 / res.noise, res.noise, res.n_glass);
		CHECK(open == 36);
		CHECK(glass == (run == 0 ? 64u : 0u));
		alpha_result_free(&res);
	}
	var_scene_free(vo, vr);
	free_scene();
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_opaque_disc);
	RUN(test_glass_ball_holes);
	RUN(test_handle_and_thin_glass);
	RUN(test_blind_hole);
	RUN(test_specks);
	RUN(test_low_contrast);
	RUN(test_noisy_band);
	RUN(test_misregistration);
	RUN(test_spurs);
	RUN(test_rim);
	RUN(test_saturated);
	RUN(test_flags_channel);
	RUN(test_thresholds_from_noise);
	RUN(test_edge_at_threshold);
	RUN(test_hole_noise_z);
	RUN(test_weak_glass_hole);
	RUN(test_errors);
	return check_done();
}
