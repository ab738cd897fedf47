#include "tests/sim/sensor.h"

#include <math.h>
#include <string.h>

#include "lib/parallel.h"
#include "lib/rng.h"

struct expose_ctx {
	const struct rig_camera *cam;
	const struct vt_image *in;
	struct vt_image *out;
	const struct sensor_shot *shot;
	double k, gain, maxdn;
	struct rig_curve curve; /* the camera's response, prepared once per frame */
};

#define SENSOR_PAR_MIN_PX ((size_t)256 * 256)

double sensor_electrons(struct rng *r, double mean, double read_noise_e)
{
	double e;

	if (mean < 30) { /* Poisson by inversion: exact for the dim pixels where it matters */
		double l = exp(-mean), p = 1, k = 0;
		do {
			k++;
			p *= rng_uniform(r);
		} while (p > l && k < 200);
		e = k - 1;
	} else {
		e = mean + sqrt(mean) * rng_normal(r);
	}
	return e + read_noise_e * rng_normal(r);
}

static double electrons(struct rng *r, double mean, const struct rig_camera *cam, bool noise)
{
	return noise ? sensor_electrons(r, mean, cam->read_noise_e) : mean;
}

static void expose_rows(void *ctx, size_t begin, size_t end, int thread)
{
	const struct expose_ctx *c = ctx;
	const struct rig_camera *cam = c->cam;
	size_t w = c->in->width;

	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < w; x++) {
			struct rng r;
			const float *L = img_px(c->in, x, y);
			float *o = img_px(c->out, x, y);
			rng_seed(&r, rng_hash(c->shot->seed, (uint64_t)y * w + x));
			for (int ch = 0; ch < 3; ch++) {
				int oc = ch;
				if (cam->bayer) {
					if (ch != sensor_bayer_channel(x, y))
						continue;
					oc = 0;
				}
				double rad = L[ch] > 0 && isfinite(L[ch]) ? L[ch] : 0;
				double e = electrons(&r, rad * c->k, cam, c->shot->noise);
				double xn = e * c->gain / cam->full_well_e;
				double yv = rig_curve_response(&c->curve, xn < 0 ? 0 : xn > 1 ? 1 : xn);
				o[oc] = (float)nearbyint(yv * c->maxdn);
			}
		}
}

int sensor_expose(const struct rig_camera *cam, const struct vt_image *radiance,
		  const struct sensor_shot *shot, struct vt_image *dn, struct vt_err *err)
{
	struct expose_ctx c;
	int rc;

	if (radiance->channels != 3)
		return vt_errf(err, -VT_ERANGE, "sensor: radiance must have 3 channels");
	if (!(shot->exposure_ms > 0) || shot->exposure_ms > 1e6 || shot->gain < 0 ||
	    shot->gain > 1e4)
		return vt_errf(err, -VT_ERANGE, "sensor %s: exposure %g ms / gain %g out of range",
			       cam->serial, shot->exposure_ms, shot->gain);
	rc = img_alloc(dn, radiance->width, radiance->height, cam->bayer ? 1 : 3, err);
	if (rc)
		return rc;
	c.cam = cam;
	c.in = radiance;
	c.out = dn;
	c.shot = shot;
	c.k = cam->e_per_radiance_ms * shot->exposure_ms;
	c.gain = shot->gain > 0 ? shot->gain : 1;
	c.maxdn = (double)((1u << cam->bits) - 1);
	rig_curve_prepare(&cam->response, &c.curve);
	/* a thread per frame costs more than a small frame (each pixel seeds its own noise) */
	par_for(radiance->height, 8, radiance->width * radiance->height < SENSOR_PAR_MIN_PX ? 1 : 0,
		expose_rows, &c);
	return 0;
}

uint64_t sensor_capture_seed(uint64_t base, int camera, double turntable_deg,
			     const char *pattern_spec, int light, double arc_deg,
			     double exposure_ms)
{
	uint64_t h = rng_hash(base, (uint64_t)camera), bits;

	memcpy(&bits, &turntable_deg, sizeof(bits));
	h = rng_hash(h, bits);
	for (const char *p = pattern_spec; p && *p; p++)
		h = rng_hash(h, (unsigned char)*p);
	h = rng_hash(h, (uint64_t)(int64_t)light);
	memcpy(&bits, &arc_deg, sizeof(bits));
	h = rng_hash(h, bits);
	memcpy(&bits, &exposure_ms, sizeof(bits));
	return rng_hash(h, bits);
}
