/* nominal_rig — seeded CAD-level perturbations of the true rig (nominal_rig.h). */
#include "tests/sim/nominal_rig.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "lib/rng.h"
#include "lib/vecmath.h"

#define DEG (VT_PI / 180.0)

static double uni(struct rng *r, double a)
{
	return a * (2 * rng_uniform(r) - 1);
}

/* A uniformly random direction times a length uniform in [0, max]. */
static struct vec3 offset(struct rng *r, double max)
{
	double z = uni(r, 1), phi = 2 * VT_PI * rng_uniform(r), s = sqrt(fmax(0, 1 - z * z));
	return v3_scale(v3(s * cos(phi), s * sin(phi), z), max * rng_uniform(r));
}

static struct mat3 small_rotation(struct rng *r, double max_deg)
{
	struct vec3 a = v3_norm(offset(r, 1) );
	if (!(v3_len(a) > 0.5))
		a = v3(0, 0, 1);
	return m3_rot_axis(a, max_deg * DEG * rng_uniform(r));
}

void nominal_rig_make(const struct rig *truth, uint64_t seed, struct rig *out)
{
	struct rng r;

	rng_seed(&r, rng_hash(0x6e6f6d696e616cull, seed));
	*out = *truth;
	snprintf(out->name, sizeof(out->name), "nominal (seed %llu)", (unsigned long long)seed);
	for (size_t c = 0; c < out->n_cameras; c++) {
		struct rig_camera *k = &out->cam[c];
		double f = 1 + uni(&r, NOMINAL_FOCAL_REL);
		struct mat3 d = small_rotation(&r, NOMINAL_ROT_DEG);
		k->center = v3_add(k->center, offset(&r, NOMINAL_CENTER_MM));
		k->R = m3_mul(&d, &k->R);
		k->fx *= f;
		k->fy = k->fx;
		k->cx = 0.5 * (double)k->width;
		k->cy = 0.5 * (double)k->height;
		memset(k->dist, 0, sizeof(k->dist));
		memset(&k->response, 0, sizeof(k->response));
		snprintf(k->response.kind, sizeof(k->response.kind), "gamma");
		k->response.gamma = 2.2;
		k->full_well_e *= 1 + uni(&r, NOMINAL_SENSOR_REL);
		k->read_noise_e *= 1 + uni(&r, NOMINAL_SENSOR_REL);
		k->e_per_radiance_ms *= 1 + uni(&r, NOMINAL_SENSOR_REL);
	}
	for (int m = 0; m < RIG_MAX_MONITORS; m++) {
		struct rig_monitor *mon = &out->mon[m];
		if (!mon->width_px)
			continue;
		struct mat3 d = small_rotation(&r, NOMINAL_MONITOR_DEG);
		mon->origin = v3_add(mon->origin, offset(&r, NOMINAL_MONITOR_MM));
		mon->u_axis = v3_norm(m3_apply(&d, mon->u_axis));
		mon->v_axis = v3_norm(m3_apply(&d, mon->v_axis));
		mon->pitch_mm *= 1 + uni(&r, NOMINAL_PITCH_REL);
	}
	for (size_t i = 0; i < out->n_lights; i++) {
		struct rig_light *l = &out->light[i];
		struct vec3 p = v3_add(rig_light_position(truth, i, 0), offset(&r, NOMINAL_LIGHT_MM));
		struct vec3 q = v3_sub(p, v3(0, 0, out->light_arc_z0_mm));
		l->distance_mm = v3_len(q);
		l->elevation_deg = asin(q.z / l->distance_mm) / DEG;
		l->azimuth_deg = atan2(q.y, q.x) / DEG;
	}
}
