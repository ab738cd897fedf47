/*
 * test_calib_lights — light positions and the light turntable's axis from a
 * mirror ball's highlights in the simulator (issue 15), against the true
 * rig, from a nominal start off by about 20 mm; and too few ball places
 * (fewer than 4, or a path under 0.3 m) refused with a clear error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/sim_calib.h"
#include "tests/unit/check.h"
#include "workers/calib_lights.h"
#include "workers/calib_response.h"

#define NARC 4 /* 0, 80, 160, 240 degrees of the plan's 0..240 */
#define BALL_R 40.0

static struct rig g_rig;
static struct callight_obs g_obs[4096];
static size_t g_nobs;
static int g_ok;
static const int g_cams[] = { 0, 5 };
#define NCAM 2
static const double g_tt[] = { 0, 90, 180, 270 };
#define NPOS 4

/* Highlights of every light at every arc angle, ball at (radius, 0, BALL_R) turned by tt. */
static int observe(double radius, const double *tts, size_t npos, int ncam, int narc,
		   size_t *nobs)
{
	struct vt_err err = { "" };
	struct scene *sc = NULL;
	double arc[NARC];
	int rc;

	for (int a = 0; a < NARC; a++)
		arc[a] = 80.0 * a;
	if ((rc = simcal_ball_scene(v3(radius, 0, BALL_R), BALL_R, 0.9, &sc, &err)))
		return printf("  %s\n", err.msg), rc;
	*nobs = 0;
	for (size_t p = 0; p < npos; p++)
		for (int ci = 0; ci < ncam; ci++) {
			struct transport tr;
			int c = g_cams[ci];
			if ((rc = simcal_scene_transport(NULL, &g_rig, sc, (uint64_t)(radius * 1000), c,
							 tts[p], 16, narc, arc, &tr, &err))) {
				printf("  %s\n", err.msg);
				scene_free(sc);
				return rc;
			}
			/* where the ball is: its nominal place, projected, with a margin */
			double th = tts[p] * VT_PI / 180, circ[3];
			struct vec3 bc = v3(radius * cos(th), radius * sin(th), BALL_R);
			rig_camera_project(&g_rig.cam[c], bc, &circ[0], &circ[1]);
			circ[2] = 1.3 * BALL_R * g_rig.cam[c].fx / v3_len(v3_sub(bc, g_rig.cam[c].center));
			for (int a = 0; a < narc; a++)
				for (size_t l = 0; l < g_rig.n_lights; l++) {
					struct simcal_shot s = { { NULL, NULL }, (int)(a * g_rig.n_lights + l),
								 0.01, true, 0 };
					struct vt_image dn = { 0 }, lin = { 0 };
					s.seed = rng_hash(rng_hash(77, p * 100 + (uint64_t)c), (uint64_t)(a * 8) + l);
					if ((rc = simcal_frame(&g_rig, &tr, &s, &dn, &err)) ||
					    (rc = calresp_linearize(&g_rig.cam[c].response, g_rig.cam[c].bits, &dn,
								    &lin, &err))) {
						printf("  %s\n", err.msg);
						break;
					}
					double px, py, pk;
					if (callight_highlight(&lin, circ, 40, 2, &px, &py, &pk) &&
					    *nobs < sizeof(g_obs) / sizeof(g_obs[0])) {
						struct callight_obs *o = &g_obs[(*nobs)++];
						o->position = (int)p;
						o->camera = c;
						o->light = (int)l;
						o->arc_deg = arc[a];
						o->px = px;
						o->py = py;
					}
					img_free(&dn);
					img_free(&lin);
				}
			tr_free(&tr);
		}
	scene_free(sc);
	return 0;
}

static void setup(void)
{
	struct vt_err err = { "" };

	if (rig_load("etc/rig-sim.json", &g_rig, &err)) {
		printf("  %s\n", err.msg);
		return;
	}
	if (observe(150, g_tt, NPOS, NCAM, NARC, &g_nobs))
		return;
	g_ok = 1;
}

static void nominal(struct rig *r, uint64_t seed)
{
	struct rng g;

	*r = g_rig;
	rng_seed(&g, seed);
	for (size_t l = 0; l < r->n_lights; l++) {
		r->light[l].distance_mm += 12 * rng_normal(&g);
		r->light[l].elevation_deg += 1.0 * rng_normal(&g);
		r->light[l].azimuth_deg += 1.0 * rng_normal(&g);
	}
}

static void test_lights(void)
{
	struct vt_err err = { "" };
	struct rig init;
	struct callight_result r;

	if (!g_ok) {
		SKIP("no observations");
		return;
	}
	nominal(&init, 5);
	printf("  %zu highlights from %d places x %d cameras x %d arc angles x %zu lights\n", g_nobs,
	       NPOS, NCAM, NARC, g_rig.n_lights);
	CHECK_OK(callight_fit(&init, g_obs, g_nobs, NPOS, BALL_R, &r, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	struct vec3 O = v3(0, 0, 70);
	double worst_deg = 0, worst_mm = 0, start_mm = 0;
	for (size_t l = 0; l < g_rig.n_lights; l++)
		for (int a = 0; a < 11; a++) { /* all 11 arc angles of the plan, 6 of them fitted */
			struct vec3 t = rig_light_position(&g_rig, l, 24.0 * a);
			struct vec3 f = callight_position(&r, (int)l, 24.0 * a);
			struct vec3 dt = v3_norm(v3_sub(t, O)), df = v3_norm(v3_sub(f, O));
			double ang = atan2(v3_len(v3_cross(dt, df)), v3_dot(dt, df)) * 180 / VT_PI;
			worst_deg = fmax(worst_deg, ang);
			worst_mm = fmax(worst_mm, v3_len(v3_sub(f, t)));
			start_mm = fmax(start_mm, v3_len(v3_sub(rig_light_position(&init, l, 24.0 * a), t)));
		}
	double axis_deg = acos(fmin(1, r.axis_dir.z)) * 180 / VT_PI;
	printf("  lights: worst direction %.4f deg, worst position %.2f mm (start %.1f mm); axis tilt "
	       "%.4f deg (sigma %.4f), offset %.2f mm (sigma %.2f); RMS %.3f mrad, %zu used, %zu "
	       "rejected\n", worst_deg, worst_mm, start_mm, axis_deg, r.sigma_axis_deg,
	       hypot(r.axis_point.x, r.axis_point.y), r.sigma_axis_mm, r.rms_mrad, r.n_used,
	       r.n_rejected);
	CHECK(worst_deg < 0.25);
	CHECK(worst_mm < 25);
	/* into the rig's own light model (about z): the same positions at arc angle 0 */
	struct rig applied = init;
	callight_apply(&r, &applied);
	for (size_t l = 0; l < g_rig.n_lights; l++)
		CHECK(v3_len(v3_sub(rig_light_position(&applied, l, 0), r.light[l])) < 1e-6);
	json_t *j = callight_result_json(&r, g_rig.n_lights, NPOS);
	CHECK(j && json_array_size(json_object_get(j, "lights_at_arc_0")) == g_rig.n_lights);
	json_decref(j);
}

static void test_too_few_places(void)
{
	struct vt_err err = { "" };
	struct rig init;
	struct callight_result r;
	size_t n3 = 0, nclose = 0;

	if (!g_ok) {
		SKIP("no observations");
		return;
	}
	nominal(&init, 6);
	for (size_t k = 0; k < g_nobs; k++)
		if (g_obs[k].position < 3)
			n3++;
	CHECK(callight_fit(&init, g_obs, n3, 3, BALL_R, &r, &err) == -VT_ERANGE);
	printf("  3 places: %s\n", err.msg);
	/* four places within 30 mm of the axis: a path of 4 x 42 mm */
	CHECK_OK(observe(30, g_tt, NPOS, 2, 1, &nclose));
	CHECK(callight_fit(&init, g_obs, nclose, NPOS, BALL_R, &r, &err) == -VT_ERANGE);
	printf("  4 close places: %s\n", err.msg);
	CHECK(strstr(err.msg, "path") != NULL);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	setup();
	RUN(test_lights);
	RUN(test_too_few_places);
	return check_total_failed_;
}
