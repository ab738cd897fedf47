/* envgen — formula environment maps (envgen.h). */
#include "tests/sim/envgen.h"

#include <math.h>
#include <string.h>

#include "lib/vecmath.h"

const char *const envgen_name[ENVGEN_N_KINDS] = { "sun-sky", "bands" };

#define DEG (VT_PI / 180)
#define SUN_AZ_DEG 60.0
#define SUN_EL_DEG 35.0
#define SUN_RADIUS_DEG 1.5
#define SUN_SHARE 0.7           /* of the irradiance on a horizontal plane */
#define BAND_DEG 5.0
#define BAND_EXTENT_DEG 35.0
#define BAND_HUE_TURN_DEG 360.0

int envgen_kind_of(const char *name)
{
	for (int k = 0; k < ENVGEN_N_KINDS; k++)
		if (name && !strcmp(name, envgen_name[k]))
			return k;
	return -1;
}

/* The direction through point (x, y) of the map (texel centres at half-integers). */
static struct vec3 texel_dir(size_t w, size_t h, double x, double y)
{
	double phi = x / (double)w * 2 * VT_PI - VT_PI, theta = y / (double)h * VT_PI;
	return v3(sin(theta) * cos(phi), sin(theta) * sin(phi), cos(theta));
}

static struct vec3 sun_dir(void)
{
	return v3(cos(SUN_EL_DEG * DEG) * cos(SUN_AZ_DEG * DEG),
		  cos(SUN_EL_DEG * DEG) * sin(SUN_AZ_DEG * DEG), sin(SUN_EL_DEG * DEG));
}

/* The sky and ground without the disc: zenith blue to pale horizon, a glow round the sun. */
static void sky(struct vec3 d, double rgb[3])
{
	static const double zen[3] = { 0.12, 0.25, 0.75 }, hor[3] = { 0.65, 0.75, 0.9 },
			    gnd[3] = { 0.10, 0.085, 0.07 }, glow[3] = { 1.0, 0.85, 0.6 };
	double g = acos(fmax(-1.0, fmin(1.0, v3_dot(d, sun_dir()))));
	if (d.z >= 0) {
		double t = sqrt(d.z);
		for (int c = 0; c < 3; c++)
			rgb[c] = hor[c] * (1 - t) + zen[c] * t + 0.6 * glow[c] * exp(-g / (10 * DEG));
	} else {
		/* the ground, lit a little brighter near the horizon */
		double t = fmin(1.0, -d.z / 0.1);
		for (int c = 0; c < 3; c++)
			rgb[c] = gnd[c] * (1 - t) + 0.7 * gnd[c] * t + (1 - t) * 0.3 * hor[c];
	}
}

static double fracd(double v)
{
	return v - floor(v);
}

/* Fully saturated hue h in [0, 1) at value 1. */
static void hue_rgb(double h, double rgb[3])
{
	double s = 6 * fracd(h);
	int i = (int)s;
	double f = s - i;
	double t[6][3] = { { 1, f, 0 }, { 1 - f, 1, 0 }, { 0, 1, f },
			   { 0, 1 - f, 1 }, { f, 0, 1 }, { 1, 0, 1 - f } };
	for (int c = 0; c < 3; c++)
		rgb[c] = t[i % 6][c];
}

static void bands(struct vec3 d, double rgb[3])
{
	double el = asin(fmax(-1.0, fmin(1.0, d.z))) / DEG;
	if (fabs(el) >= BAND_EXTENT_DEG) {
		rgb[0] = rgb[1] = rgb[2] = 0.05;
		return;
	}
	double az = atan2(d.y, d.x) / DEG;
	double k = floor((el + BAND_EXTENT_DEG) / BAND_DEG);
	hue_rgb(k / 6 + az / BAND_HUE_TURN_DEG, rgb);
	for (int c = 0; c < 3; c++)
		rgb[c] *= 2;
}

int envgen_make(enum envgen_kind kind, size_t width, size_t height, struct vt_image *out,
		struct vt_err *err)
{
	if ((int)kind < 0 || kind >= ENVGEN_N_KINDS)
		return vt_errf(err, -VT_EUSAGE, "envgen: unknown map kind %d", (int)kind);
	if (width < 8 || height < 4 || width > 16384 || height > 16384)
		return vt_errf(err, -VT_EUSAGE, "envgen: map size %zux%zu outside 8x4..16384x16384",
			       width, height);
	int rc = img_alloc(out, width, height, 3, err);
	if (rc)
		return rc;
	double sky_e = 0, disc_e = 0; /* irradiance on a horizontal plane: sky, the disc at radiance 1 */
	double cos_r = cos(SUN_RADIUS_DEG * DEG);
	struct vec3 s = sun_dir();
	for (size_t y = 0; y < height; y++) {
		/* solid angle of a texel of this row */
		double th0 = (double)y / (double)height * VT_PI, th1 = (double)(y + 1) / (double)height * VT_PI;
		double domega = (cos(th0) - cos(th1)) * 2 * VT_PI / (double)width;
		for (size_t x = 0; x < width; x++) {
			float *p = img_px(out, x, y);
			struct vec3 d = texel_dir(width, height, (double)x + 0.5, (double)y + 0.5);
			double rgb[3];
			if (kind == ENVGEN_BANDS) {
				bands(d, rgb);
			} else {
				sky(d, rgb);
				if (d.z > 0)
					sky_e += (0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]) * d.z * domega;
				/* the disc's cover of this texel, 4 x 4 samples */
				int in = 0;
				if (v3_dot(d, s) > cos(SUN_RADIUS_DEG * DEG + 2 * VT_PI / (double)width + VT_PI / (double)height))
					for (int j = 0; j < 16; j++) {
						struct vec3 q = texel_dir(width, height, (double)x + 0.125 + 0.25 * (j % 4),
									  (double)y + 0.125 + 0.25 * (j / 4));
						in += v3_dot(q, s) >= cos_r;
					}
				if (in) {
					disc_e += in / 16.0 * domega * s.z;
					/* mark: the disc's cover, negative so the second pass can tell it */
					rgb[0] = -(in / 16.0);
				}
			}
			for (int c = 0; c < 3; c++)
				p[c] = (float)rgb[c];
		}
	}
	if (kind == ENVGEN_SUN_SKY) {
		if (!(disc_e > 0)) {
			img_free(out);
			return vt_errf(err, -VT_ERANGE, "envgen: the sun falls between texels at %zux%zu",
				       width, height);
		}
		/* the disc's radiance so that it gives SUN_SHARE of the horizontal irradiance */
		double lsun = SUN_SHARE / (1 - SUN_SHARE) * sky_e / disc_e;
		static const double sun_col[3] = { 1.0, 0.93, 0.82 };
		double sl = 0.2126 * sun_col[0] + 0.7152 * sun_col[1] + 0.0722 * sun_col[2];
		for (size_t y = 0; y < height; y++)
			for (size_t x = 0; x < width; x++) {
				float *p = img_px(out, x, y);
				if (p[0] >= 0)
					continue;
				double cover = -p[0], rgb[3];
				sky(texel_dir(width, height, (double)x + 0.5, (double)y + 0.5), rgb);
				for (int c = 0; c < 3; c++)
					p[c] = (float)(rgb[c] * (1 - cover) + cover * lsun * sun_col[c] / sl);
			}
	}
	return 0;
}
