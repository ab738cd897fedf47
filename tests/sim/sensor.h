/*
 * sensor — the simulated camera's sensor: radiance frame -> digital numbers.
 *
 * electrons = radiance * e_per_radiance_ms * exposure_ms (rig camera), plus
 * shot noise (Poisson, Gaussian above 30 e-) and read noise; times the gain;
 * normalised by the full well and clipped (saturation); through the camera's
 * non-linear response curve; quantised to `bits`. Bayer sensors keep one
 * channel per pixel in the RG/GB mosaic (R at even row, even column).
 *
 * Noise is drawn from a stream seeded by `seed` and the pixel index only, so
 * a capture's identity (camera, turntable position, pattern, light state,
 * exposure — hashed by the caller) fixes its noise, whatever the order or
 * time of capture.
 */
#ifndef VT_SENSOR_H
#define VT_SENSOR_H

#include <stdbool.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

struct sensor_shot {
	double exposure_ms;     /* > 0 */
	double gain;            /* linear, >= 1 (0 means 1) */
	bool noise;             /* shot and read noise on */
	uint64_t seed;          /* capture identity */
};

/*
 * Expose: radiance (W x H x 3) -> dn (allocated here): W x H x 3 for RGB
 * cameras, W x H x 1 for Bayer, values integral in [0, 2^bits - 1].
 */
/* One pixel's electrons for a mean of MEAN: shot noise (Poisson, exact below 30)
 * plus Gaussian read noise of READ_NOISE_E; what sensor_expose draws. */
struct rng;
double sensor_electrons(struct rng *r, double mean, double read_noise_e);

int sensor_expose(const struct rig_camera *cam, const struct vt_image *radiance,
		  const struct sensor_shot *shot, struct vt_image *dn, struct vt_err *err);

/* Bayer channel (0 R, 1 G, 2 B) of pixel (x, y) in the RG/GB mosaic. */
static inline int sensor_bayer_channel(size_t x, size_t y)
{
	return (int)((y & 1) + (x & 1));
}

/* Hash a capture's identity into a noise seed. */
uint64_t sensor_capture_seed(uint64_t base, int camera, double turntable_deg,
			     const char *pattern_spec, int light, double arc_deg,
			     double exposure_ms);

#endif
