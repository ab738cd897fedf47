/*
 * coverage — the parts of a lat-long environment the rig samples, as
 * directions (paper §3: Omega_h, the monitors behind and under the object;
 * Omega_l, the light arc), for light accounting (DESIGN §9 "coverage
 * ceiling", issue 14): the truth rendered in the map masked to one part is
 * that part's light, and the render in the same masked map is what the model
 * gives for it.
 *
 * Parts, for a direction d seen from one point c (lab frame, the object at
 * turntable angle tt): COV_BACK if the ray c + t d meets the back monitor
 * (fixed in the lab), COV_BOTTOM if it meets the bottom monitor (where it
 * stands at tt), the nearer when both; else COV_LIGHTS if the nearest light
 * direction (from c, over every light lit at every arc rotation) is within
 * the cap; else COV_NONE, light the rig never sampled. The light cells are
 * those of render/relight.h: cap = the median angle between neighbouring
 * light directions, at least 10 degrees, and the monitors' directions left
 * to the monitors, so COV_LIGHTS is exactly where C' (eq. 6) takes light
 * from when rendering at a captured turntable angle. At a turntable angle
 * between captured positions the viewpoints' samples are turned by the
 * difference (relight.h); the parts here stay those of the rig at tt.
 * Why one point and not the exit point of every path: the environment is at
 * infinity both for the truth and for the renderer, which looks the map up
 * by direction; c is the light arc's centre by default (relight.h uses it).
 *
 * Workload: one label per texel of a map, once per map size and turntable
 * angle (a few ms for 512 x 256 with 44 lights).
 */
#ifndef VT_COVERAGE_H
#define VT_COVERAGE_H

#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "lib/vecmath.h"

enum cov_part { COV_BACK = 0, COV_BOTTOM = 1, COV_LIGHTS = 2, COV_NONE = 3, COV_N_PARTS = 4 };

/* Display names of the parts: "back", "bottom", "lights", "none". */
extern const char *const cov_part_name[COV_N_PARTS];

struct cov {
	struct vec3 centre;             /* lab frame, mm: directions are seen from here */
	struct vec3 mon_o[2], mon_u[2], mon_v[2]; /* RIG_BACK, RIG_BOTTOM at tt, lab frame */
	double mon_w_mm[2], mon_h_mm[2]; /* 0: no such monitor */
	size_t n_lights;
	struct vec3 *light;             /* n_lights unit directions from centre; owned */
	double cap_rad;                 /* light cell radius */
};

/*
 * The parts for the rig at turntable angle tt_deg, lights light[i] lit at arc
 * rotation rotation_deg[i] (i < n; n = 0: no light part). centre: NULL for the
 * light arc's centre (0, 0, light_arc_z0_mm). Free with cov_free().
 */
int cov_init(const struct rig *rig, double tt_deg, const struct vec3 *centre, const int *light,
	     const double *rotation_deg, size_t n, struct cov *c, struct vt_err *err);
void cov_free(struct cov *c);

/* The part of unit direction d (lab frame). */
enum cov_part cov_classify(const struct cov *c, struct vec3 d);

/*
 * Labels (w x h bytes, caller-provided) of the texels of a w x h lat-long map
 * (tests/sim/trace.h convention, texel centres).
 */
void cov_label_map(const struct cov *c, size_t w, size_t h, uint8_t *label);

/*
 * out (allocated here, free with img_free): env with every texel whose label
 * is not in part_mask (bits 1 << COV_*) set to 0.
 */
int cov_mask_map(const struct vt_image *env, const uint8_t *label, unsigned part_mask,
		 struct vt_image *out, struct vt_err *err);

#endif
