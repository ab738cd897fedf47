/* Unit tests of tests/sim/envgen: the formula maps hold what their header promises. */
#include <math.h>
#include <stdio.h>

#include "lib/vecmath.h"
#include "tests/sim/envgen.h"
#include "tests/sim/trace.h"
#include "tests/unit/check.h"

static double lum(const float *p)
{
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

/*
 * The sun: the disc's centroid lies where trace_envmap_uv puts azimuth 60°,
 * elevation 35°; the disc gives 70 % of the irradiance on a horizontal plane
 * (integrated here over texel solid angles, on two grids); every texel finite
 * and non-negative.
 */
static void test_sun_sky(void)
{
	static const size_t sz[2][2] = { { 512, 256 }, { 1024, 512 } };
	for (int g = 0; g < 2; g++) {
		struct vt_image m = { 0 };
		struct vt_err err = { "" };
		size_t w = sz[g][0], h = sz[g][1];
		CHECK_OK(envgen_make(ENVGEN_SUN_SKY, w, h, &m, &err));
		if (!m.data)
			return;
		double peak = 0, e_all = 0, e_sun = 0, cx = 0, cy = 0, cw = 0;
		bool finite = true;
		for (size_t y = 0; y < h; y++) {
			double th0 = (double)y / (double)h * VT_PI, th1 = (double)(y + 1) / (double)h * VT_PI;
			double dom = (cos(th0) - cos(th1)) * 2 * VT_PI / (double)w;
			double z = cos(((double)y + 0.5) / (double)h * VT_PI);
			for (size_t x = 0; x < w; x++) {
				const float *p = img_px(&m, x, y);
				for (int c = 0; c < 3; c++)
					finite = finite && isfinite(p[c]) && p[c] >= 0;
				double l = lum(p);
				peak = fmax(peak, l);
				if (l > 50) { /* the disc: far above any sky texel */
					cx += l * ((double)x + 0.5);
					cy += l * ((double)y + 0.5);
					cw += l;
				}
				if (z > 0) {
					e_all += l * z * dom;
					if (l > 50) /* the disc: far above any sky texel */
						e_sun += l * z * dom;
				}
			}
		}
		CHECK(finite);
		double u, v;
		struct vec3 s = v3(cos(35 * VT_PI / 180) * cos(60 * VT_PI / 180),
				   cos(35 * VT_PI / 180) * sin(60 * VT_PI / 180), sin(35 * VT_PI / 180));
		trace_envmap_uv(s, &u, &v);
		CHECK(cw > 0 && fabs(cx / cw - u * (double)w) <= 0.5 && fabs(cy / cw - v * (double)h) <= 0.5);
		/* the disc's edge texels are part sky: the share is a little under 70 % by this count */
		printf("  %zux%zu: sun share of horizontal irradiance %.3f, peak %.0f\n", w, h, e_sun / e_all, peak);
		CHECK(e_sun / e_all > 0.6 && e_sun / e_all < 0.72);
		img_free(&m);
	}
}

/* The bands: saturated (one channel ~0) at the horizon, dark grey far above and below. */
static void test_bands(void)
{
	struct vt_image m = { 0 };
	struct vt_err err = { "" };
	CHECK_OK(envgen_make(ENVGEN_BANDS, 512, 256, &m, &err));
	if (!m.data)
		return;
	size_t sat = 0;
	for (size_t x = 0; x < 512; x++) {
		const float *p = img_px(&m, x, 128), *top = img_px(&m, x, 10), *bot = img_px(&m, x, 245);
		double lo = fmin(p[0], fmin(p[1], p[2])), hi = fmax(p[0], fmax(p[1], p[2]));
		sat += hi > 1.9 && lo < 0.01;
		CHECK(fabs(top[0] - 0.05f) < 1e-6 && fabs(bot[2] - 0.05f) < 1e-6);
	}
	/* the hue passes through pure red, green, blue ... only at a few columns; most have one dark channel */
	CHECK(sat > 400);
	/* neighbouring bands differ in colour */
	const float *a = img_px(&m, 100, 128), *b = img_px(&m, 100, 128 + 8);
	CHECK(fabs(a[0] - b[0]) + fabs(a[1] - b[1]) + fabs(a[2] - b[2]) > 0.5);
	img_free(&m);
}

static void test_bad_input(void)
{
	struct vt_image m = { 0 };
	struct vt_err err = { "" };
	CHECK(envgen_make(ENVGEN_BANDS, 4, 4, &m, &err) == -VT_EUSAGE && m.data == NULL);
	CHECK(envgen_make((enum envgen_kind)7, 64, 32, &m, &err) == -VT_EUSAGE && m.data == NULL);
	CHECK(envgen_kind_of("bands") == ENVGEN_BANDS && envgen_kind_of("sun-sky") == ENVGEN_SUN_SKY);
	CHECK(envgen_kind_of("moon") == -1 && envgen_kind_of(NULL) == -1);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_sun_sky);
	RUN(test_bands);
	RUN(test_bad_input);
	return check_done();
}
