/*
 * sim_calib — the simulator's calibration scenes (issue 15): the empty rig
 * (no object: monitor codes, ramps, flat fields) and a mirror ball at a given
 * place on the turntable, rendered through the same transport, backdrop
 * patterns and sensor as every other capture (transport.h, pattern.h,
 * sensor.h), so a calibration solver sees what the rig's cameras would.
 *
 * A frame: the monitors show pat[RIG_BACK], pat[RIG_BOTTOM] (NULL = black),
 * at most one light slot is on at full power, the camera exposes for
 * exposure_ms, and the sensor adds noise seeded by `seed` (two frames of a
 * flat-field pair differ only in their seed; the daemon's captures hash
 * their identity instead, sensor_capture_seed).
 */
#ifndef VT_SIM_CALIB_H
#define VT_SIM_CALIB_H

#include <stdbool.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/pattern.h"
#include "lib/rig.h"
#include "tests/sim/scene.h"
#include "tests/sim/transport.h"

struct simcal_shot {
	const struct pattern *pat[RIG_MAX_MONITORS]; /* NULL: black */
	int light_slot;         /* -1: all lights off; else arc_index * n_lights + light */
	double exposure_ms;
	bool noise;
	uint64_t seed;
};

/*
 * The object-free transport of `camera` at turntable_deg (spp rays per
 * pixel; n_arc light arc angles), through the cache folder when not NULL.
 */
int simcal_empty_transport(const char *cache_dir, const struct rig *rig, int camera,
			   double turntable_deg, int spp, struct transport *tr,
			   struct vt_err *err);

/*
 * The transport of `scene` (the mirror ball) for camera at turntable_deg with
 * n_arc light-arc angles, through the cache folder when not NULL.
 */
int simcal_scene_transport(const char *cache_dir, const struct rig *rig,
			   const struct scene *scene, uint64_t scene_id, int camera,
			   double turntable_deg, int spp, int n_arc, const double *arc_deg,
			   struct transport *tr, struct vt_err *err);

/*
 * A mirror ball of radius_mm whose centre is at `center` in the turntable
 * frame (at angle 0; it turns with the turntable), reflectance refl, as a
 * scene (written to a temporary file and loaded; free with scene_free).
 */
int simcal_ball_scene(struct vec3 center, double radius_mm, double refl, struct scene **out,
		      struct vt_err *err);

/* Radiance of one frame (camera size x 3), no sensor. */
int simcal_radiance(const struct rig *rig, const struct transport *tr,
		    const struct simcal_shot *s, struct vt_image *rad, struct vt_err *err);

/* DN of one frame (camera size x 3, or x 1 for Bayer), values in [0, 2^bits - 1]. */
int simcal_frame(const struct rig *rig, const struct transport *tr, const struct simcal_shot *s,
		 struct vt_image *dn, struct vt_err *err);

#endif
