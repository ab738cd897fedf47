/*
 * workers/exposure: the exposure chooser on a flat black pattern (one short
 * exposure), a sweep whose stripe brightens (the bracket follows the
 * brightest pixel), a metering frame with saturated pixels (the shortest
 * stays), a scene that needs all four exposures, and the equal-error
 * target (vs_fixed: only exposures no pixel that matters uses are left out);
 * each choice checked against the merge's noise model.
 */
#include "tests/unit/check.h"

#include <math.h>

#include "lib/rig.h"
#include "workers/exposure.h"
#include "workers/hdr.h"

static struct rig rig;
static const double br[4] = { 2, 8, 32, 128 };

/* A W x 1 radiance frame from n pixels at values L[i] (counts c[i]), tiny variance. */
static void meter_of(const double *L, const size_t *c, size_t n, struct expo_meter *m,
		     const struct vt_image *flags)
{
	struct vt_image rad, var;
	struct vt_err err = { "" };
	size_t w = 0, k = 0;

	for (size_t i = 0; i < n; i++)
		w += c[i];
	CHECK_OK(img_alloc(&rad, w, 1, 3, &err));
	CHECK_OK(img_alloc(&var, w, 1, 3, &err));
	for (size_t i = 0; i < n; i++)
		for (size_t j = 0; j < c[i]; j++, k++)
			for (int ch = 0; ch < 3; ch++) {
				rad.data[k * 3 + ch] = (float)L[i];
				var.data[k * 3 + ch] = (float)(1e-4 * L[i] * L[i]);
			}
	expo_meter_image(&rad, &var, flags, m);
	img_free(&rad);
	img_free(&var);
}

static void test_black(void)
{
	struct expo_meter m;
	struct expo_target t = { .rel_sd = 0.01, .floor_frac = 1, .headroom = 2 };
	struct vt_image rad, var;
	struct vt_err err = { "" };
	double worst = -1;

	/* a black frame as the merge reports it: zero radiance with its read-noise variance */
	CHECK_OK(img_alloc(&rad, 64, 48, 3, &err));
	CHECK_OK(img_alloc(&var, 64, 48, 3, &err));
	for (size_t i = 0; i < img_count(&var); i++) {
		rad.data[i] = (float)(i % 7 == 0 ? 2e-6 : 0); /* below its noise */
		var.data[i] = (float)(4e-11);
	}
	expo_meter_image(&rad, &var, NULL, &m);
	CHECK(m.n == 0);
	CHECK(expo_choose(&rig.cam[0], 1, br, 4, &m, &t, &worst) == 1u); /* 2 ms alone */
	CHECK(worst == 0);
	img_free(&rad);
	img_free(&var);
}

static void test_sweep_follows_brightest(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	struct expo_target t = { .rel_sd = 0.02, .floor_frac = 1, .headroom = 2 };
	const double peak[3] = { 0.05, 0.5, 3 };
	const int want[3] = { 3, 1, 0 }; /* the shortest chosen: 128, 8, 2 ms */
	int last_shortest = 99;

	for (int k = 0; k < 3; k++) {
		/* a Gaussian stripe of this peak across 200 pixels, black elsewhere */
		double L[200];
		size_t c[200];
		for (int i = 0; i < 200; i++) {
			double x = (i - 100) / 12.0;
			L[i] = peak[k] * exp(-0.5 * x * x);
			c[i] = 1;
		}
		struct expo_meter m;
		double worst;
		meter_of(L, c, 200, &m, NULL);
		uint32_t mask = expo_choose(cam, 1, br, 4, &m, &t, &worst);
		printf("  stripe peak %g: mask 0x%x, worst sd/bound %.2f\n", peak[k], mask, worst);
		CHECK(worst <= 1);
		int shortest = __builtin_ctz(mask);
		CHECK(shortest == want[k]);
		CHECK(shortest < last_shortest); /* brighter: a shorter exposure */
		last_shortest = shortest;
		/* the brightest pixel is measured by the chosen exposure at its bound */
		double sd = expo_merged_sd(cam, 1, br, 4, mask, peak[k], 0);
		CHECK(isfinite(sd) && sd <= t.rel_sd * peak[k] * 1.0001);
	}
}

static void test_saturated_meter_keeps_shortest(void)
{
	struct expo_target t = { .rel_sd = 0.02, .floor_frac = 1, .headroom = 2 };
	struct vt_image flags;
	struct vt_err err = { "" };
	const double L[2] = { 0.05, 8.3 };
	const size_t c[2] = { 100, 1 };
	struct expo_meter m;

	CHECK_OK(img_alloc(&flags, 101, 1, 1, &err));
	flags.data[100] = HDR_SATURATED;
	meter_of(L, c, 2, &m, &flags);
	CHECK(m.sat);
	CHECK((expo_choose(&rig.cam[0], 1, br, 4, &m, &t, NULL) & 1u) != 0);
	img_free(&flags);
}

/*
 * Three populations: a highlight only the 2 ms exposure holds, mid pixels
 * the 32 ms one saturates (so they need 8 ms), and dim pixels whose noise
 * bound takes every millisecond the long exposures give.
 */
static void test_needs_all_four(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	/* the dim population sits just above a histogram bin's lower edge (10^-1.75) */
	const double L[3] = { 3, 0.9, 0.0178 };
	const size_t c[3] = { 5, 50, 500 };
	struct expo_target t = { .rel_sd = 0.0175, .floor_frac = 0.01, .headroom = 2 };
	struct expo_meter m;
	double worst;

	meter_of(L, c, 3, &m, NULL);
	uint32_t mask = expo_choose(cam, 1, br, 4, &m, &t, &worst);
	printf("  mask 0x%x worst %.3f; dim sd all four %.3g, without 32 ms %.3g (bound %.3g)\n",
	       mask, worst, expo_merged_sd(cam, 1, br, 4, 0xF, L[2], 0),
	       expo_merged_sd(cam, 1, br, 4, 0xB, L[2], 0), t.rel_sd * L[2]);
	CHECK(mask == 0xFu);
	CHECK(worst <= 1);
	/* each exposure is needed: without it some population misses its bound */
	for (int drop = 0; drop < 4; drop++) {
		uint32_t sub = 0xFu & ~(1u << drop);
		bool miss = false;
		for (int k = 0; k < 3; k++) {
			double sd = expo_merged_sd(cam, 1, br, 4, sub, L[k], 0);
			double b = t.rel_sd * fmax(L[k], t.floor_frac * m.L_rms);
			miss |= !(sd <= b);
		}
		/* without 2 ms the highlight (at twice its metered value) is clear in none */
		if (drop == 0)
			miss |= expo_merged_sd(cam, 1, br, 4, sub, 2 * L[0], 0) == INFINITY;
		CHECK(miss);
	}
}

/*
 * vs_fixed 1 (equal error): an exposure is left out only when it adds
 * nothing to any pixel that matters, so each population's merged sd is the
 * whole bracket's; mask_frac leaves out the pixels below that share of the
 * brightest.
 */
static void test_vs_fixed(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	const double L[3] = { 3, 0.9, 0.0178 };
	const size_t c[3] = { 5, 50, 500 };
	struct expo_target t = { .rel_sd = 0.01, .floor_frac = 1, .headroom = 1, .vs_fixed = 1 };
	struct expo_meter m;
	double worst;

	/* highlight and mid pixels only: 32 and 128 ms saturate on both */
	meter_of(L, c, 2, &m, NULL);
	uint32_t mask = expo_choose(cam, 1, br, 4, &m, &t, &worst);
	printf("  bright only: mask 0x%x worst %.4f\n", mask, worst);
	CHECK(mask == 0x3u);
	CHECK(worst <= 1);
	for (int k = 0; k < 2; k++)
		CHECK(expo_merged_sd(cam, 1, br, 4, mask, L[k], 0) <=
		      expo_merged_sd(cam, 1, br, 4, 0xF, L[k], 0));
	/* the rel_sd target would drop exposures the dim pixels use; equal error keeps all */
	meter_of(L, c, 3, &m, NULL);
	mask = expo_choose(cam, 1, br, 4, &m, &t, &worst);
	printf("  with dim pixels: mask 0x%x worst %.4f\n", mask, worst);
	CHECK(mask == 0xFu);
	t.vs_fixed = 0;
	CHECK(expo_choose(cam, 1, br, 4, &m, &t, NULL) != 0xFu);
	/* dim pixels under 1 % of the brightest do not matter to mask_frac 0.01 */
	t.vs_fixed = 1;
	t.mask_frac = 0.01;
	CHECK(expo_choose(cam, 1, br, 4, &m, &t, NULL) == 0x3u);
}

int main(int argc, char **argv)
{
	struct vt_err err = { "" };

	check_init(argc, argv);
	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		printf("rig: %s\n", err.msg);
		return 1;
	}
	RUN(test_black);
	RUN(test_sweep_follows_brightest);
	RUN(test_saturated_meter_keeps_shortest);
	RUN(test_needs_all_four);
	RUN(test_vs_fixed);
	return check_done();
}
