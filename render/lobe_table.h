/*
 * lobe_table — a viewpoint's environment-matte lobes made ready for the
 * renderer (render.c's private helper): the monitors' frames, the check that
 * a fitted lobe is physical, the footprint floor (rnd_model_floor_lobes,
 * render.h) and the per-monitor lobe tables the shading reads.
 */
#ifndef VT_LOBE_TABLE_H
#define VT_LOBE_TABLE_H

#include <stdbool.h>

#include "render/render.h"
#include "workers/em_format.h"

/* A monitor of a viewpoint: pixel (a, b) is at o + pitch (a u + b v), object frame. */
struct mon_frame {
	struct vec3 o, u, v;
	double pitch, w_px, h_px;
};

static inline void view_frame(const struct rnd_view *v, int monitor, struct mon_frame *f)
{
	if (monitor == RIG_BOTTOM)
		*f = (struct mon_frame){ v->bot_origin, v->bot_u, v->bot_v, v->bot_pitch_mm, v->bot_w_px,
					 v->bot_h_px };
	else
		*f = (struct mon_frame){ v->mon_origin, v->mon_u, v->mon_v, v->mon_pitch_mm, v->mon_w_px,
					 v->mon_h_px };
}

/* The view's matte of a monitor (may be empty). */
static inline const struct vt_image *view_em(const struct rnd_view *v, int monitor)
{
	return monitor == RIG_BOTTOM ? &v->em_bottom : &v->em;
}

/* A fitted lobe that can be physical (render.h: failed fits are dropped). */
bool rnd_lobe_ok(const struct mon_frame *f, const struct em_lobe *l);

/*
 * The part of lobe l that lies on its monitor, [0, w_px] x [0, h_px], in
 * place: the amplitude times the Gaussian's mass there, the centre and
 * covariance the moments of that part. The fit models the sweeps' cut at the
 * monitor's edges (workers/envmatte.h), so its amplitude is the whole
 * Gaussian's, but the sweeps measured only the light that comes from the
 * monitor; the directions off it are C's (relight.h) or no part's. A lobe
 * within 6 sigma of no edge is left as it is. False when less than 1e-4 of
 * it is on the monitor (drop it).
 */
bool rnd_lobe_on_monitor(const struct mon_frame *f, struct em_lobe *l);

/*
 * The mass rnd_lobe_on_monitor gives a round lobe (centre u, v, both widths
 * s, monitor px) in closed form: the Gaussian is separable, so its part on
 * the monitor is the product of two normal cdf differences, 4 erfc calls
 * where the general lobe's Simpson sum takes 65 nodes of 3 exp and 2 erfc
 * each. The same rules: 1 within 6 sigma of no edge, 0 below 1e-4 or
 * beyond 7 sigma of the monitor along u. env_blend.c's carried lobes ask
 * this twice per monitor and slot, which was half a frame's CPU with the
 * Simpson sum (perf, bench_frame --threads 1 on the beer demo scan).
 */
double rnd_lobe_mass_round(const struct mon_frame *f, double u, double v, double s);

#endif
