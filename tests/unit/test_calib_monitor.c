/*
 * test_calib_monitor — monitor planes and pitch from Gray codes and phase
 * shifts in the simulator's empty rig (issue 15), against the true rig:
 * the decoder against the truth's own ray hits, the fit from a perturbed
 * start, the bottom monitor over turntable angles, and the degenerate
 * case of a monitor seen by one camera (a clear error, or the datasheet
 * pitch as a documented prior).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/sim_calib.h"
#include "tests/unit/check.h"
#include "workers/calib_graycode.h"
#include "workers/calib_monitor.h"
#include "workers/calib_response.h"

static struct rig g_rig;
static int g_ok;

static void setup(void)
{
	struct vt_err err = { "" };

	if (rig_load("etc/rig-sim.json", &g_rig, &err)) {
		printf("  %s\n", err.msg);
		return;
	}
	for (size_t c = 0; c < g_rig.n_cameras; c++)
		if (rig_camera_resize(&g_rig.cam[c], 320, 240, &err))
			return;
	g_ok = 1;
}

/* Decode monitor m as camera cam sees it at turntable tt (noise on). */
static int decode_view(int cam, int m, double tt, struct graycode_map *map, struct vt_err *err)
{
	struct transport tr;
	struct graycode_seq seq;
	const struct rig_monitor *mo = &g_rig.mon[m];
	int rc;

	if ((rc = simcal_empty_transport(NULL, &g_rig, cam, tt, 4, &tr, err)))
		return rc;
	if ((rc = graycode_plan(mo->width_px, mo->height_px, 32, 8, &seq, err))) {
		tr_free(&tr);
		return rc;
	}
	struct vt_image *fr = calloc(seq.n_frames, sizeof(*fr));
	for (size_t i = 0; i < seq.n_frames && !rc; i++) {
		struct pattern p;
		struct simcal_shot s = { { NULL, NULL }, -1, 12, true, 0 };
		struct vt_image dn = { 0 };
		s.seed = rng_hash(rng_hash(0x9e37, (uint64_t)cam * 1000 + (uint64_t)m), i);
		if ((rc = graycode_pattern(&seq, i, &p, err)))
			break;
		s.pat[m] = &p;
		if (!(rc = simcal_frame(&g_rig, &tr, &s, &dn, err)))
			rc = calresp_linearize(&g_rig.cam[cam].response, g_rig.cam[cam].bits, &dn,
					       &fr[i], err);
		img_free(&dn);
	}
	if (!rc)
		rc = graycode_decode(&seq, fr, NULL, map, err);
	for (size_t i = 0; i < seq.n_frames; i++)
		img_free(&fr[i]);
	free(fr);
	tr_free(&tr);
	return rc;
}

/* The calibration patterns: values, spec round trip, bad specs refused. */
static void test_patterns(void)
{
	struct vt_err err = { "" };
	struct pattern p, q;
	struct vt_image im = { 0 };
	char spec[512];

	CHECK_OK(pat_parse("gray:dir=0,1:bit=2:invert=1", &p, &err));
	CHECK_OK(pat_render(&p, 5, 40, &im, &err));
	for (unsigned y = 0; y < 40; y++) {
		unsigned g = y ^ (y >> 1), want = ((g >> 2) & 1u) ^ 1u;
		CHECK(img_px(&im, 3, y)[1] == (float)want);
	}
	img_free(&im);
	pat_format(&p, spec, sizeof(spec));
	CHECK_OK(pat_parse(spec, &q, &err));
	CHECK(q.kind == PAT_GRAY && q.bit == 2 && q.invert == 1 && q.dir[1] == 1);
	CHECK_OK(pat_parse("ramp:dir=1,0:offset=10:length=100:c0=0.1,0.1,0.1:c1=0.9,0.9,0.9", &p, &err));
	CHECK_OK(pat_render(&p, 200, 2, &im, &err));
	CHECK_NEAR(img_px(&im, 0, 1)[0], 0.1, 1e-6);            /* before the offset */
	CHECK_NEAR(img_px(&im, 59, 1)[0], 0.1 + 0.8 * 0.495, 1e-6); /* centre 59.5 */
	CHECK_NEAR(img_px(&im, 199, 0)[2], 0.9, 1e-6);
	img_free(&im);
	pat_format(&p, spec, sizeof(spec));
	CHECK_OK(pat_parse(spec, &q, &err));
	CHECK(q.kind == PAT_RAMP && q.length_px == 100 && q.offset_px == 10);
	CHECK_OK(pat_parse("flat:c1=0.25,0.5,0.75", &p, &err));
	CHECK_OK(pat_render(&p, 3, 3, &im, &err));
	CHECK(img_px(&im, 2, 2)[0] == 0.25f && img_px(&im, 1, 0)[2] == 0.75f);
	img_free(&im);
	CHECK(pat_parse("gray:bit=30", &p, &err) == -VT_EUSAGE);
	CHECK(pat_parse("gray:bit=1.5", &p, &err) == -VT_EUSAGE);
	CHECK(pat_parse("gray:invert=2", &p, &err) == -VT_EUSAGE);
	CHECK(pat_parse("gray:dir=0.6,0.8", &p, &err) == -VT_EUSAGE);
	CHECK(pat_parse("ramp:dir=1,0", &p, &err) == -VT_EUSAGE);
	/* the sequence: white, black, then Gray pairs and phases per axis */
	struct graycode_seq seq;
	CHECK_OK(graycode_plan(960, 540, 32, 8, &seq, &err));
	CHECK(seq.lo_bit == 4 && seq.hi_bit[0] == 9 && seq.hi_bit[1] == 9);
	CHECK(seq.n_frames == 2 + 2 * (12 + 8));
	CHECK_OK(graycode_pattern(&seq, 2, &p, &err));
	CHECK(p.kind == PAT_GRAY && p.bit == 4 && !p.invert && p.dir[0] == 1);
	CHECK_OK(graycode_pattern(&seq, 2 + 12 + 8, &p, &err));
	CHECK(p.kind == PAT_GRAY && p.dir[1] == 1);
	CHECK(graycode_pattern(&seq, seq.n_frames, &p, &err) == -VT_ERANGE);
	CHECK(graycode_plan(960, 540, 24, 8, &seq, &err) == -VT_ERANGE);
}

/* The decoded (u, v) against where each pixel's centre ray meets the true monitor. */
static void test_decode_vs_truth(void)
{
	struct vt_err err = { "" };
	struct graycode_map map;

	if (!g_ok)
		{ SKIP("no rig"); return; }
	CHECK_OK(decode_view(0, RIG_BACK, 0, &map, &err));
	const struct rig_monitor *mo = &g_rig.mon[RIG_BACK];
	struct vec3 n = v3_cross(mo->v_axis, mo->u_axis);
	double s2 = 0, big = 0;
	size_t k = 0;
	for (size_t y = 0; y < map.height; y++)
		for (size_t x = 0; x < map.width; x++) {
			size_t p = y * map.width + x;
			if (!isfinite(map.u[p]))
				continue;
			struct vec3 o, d;
			rig_camera_ray(&g_rig.cam[0], x + 0.5, y + 0.5, &o, &d);
			double t = v3_dot(v3_sub(mo->origin, o), n) / v3_dot(d, n);
			struct vec3 h = v3_sub(v3_madd(o, d, t), mo->origin);
			double u = v3_dot(h, mo->u_axis) / mo->pitch_mm, v = v3_dot(h, mo->v_axis) / mo->pitch_mm;
			double e = hypot(map.u[p] - u, map.v[p] - v);
			s2 += e * e;
			big += e > 2;
			k++;
		}
	double rms = sqrt(s2 / (double)(k ? k : 1));
	printf("  back, camera 0: %zu pixels decoded, RMS %.3f monitor px, %.0f beyond 2 px\n", k, rms,
	       big);
	CHECK(k > 0.5 * (double)(map.width * map.height));
	CHECK(rms < 0.3);
	CHECK(big < 0.002 * (double)k);
	graycode_map_free(&map);
}

static void perturb(struct rig_monitor *m, uint64_t seed)
{
	struct rng r;
	rng_seed(&r, seed);
	m->origin = v3_add(m->origin, v3(8 * rng_normal(&r), 8 * rng_normal(&r), 8 * rng_normal(&r)));
	struct mat3 R = m3_rot_z(0.8 * (VT_PI / 180) * rng_normal(&r));
	m->u_axis = m3_apply(&R, m->u_axis);
	m->v_axis = m3_apply(&R, m->v_axis);
	m->pitch_mm *= 1 + 0.008 * rng_normal(&r);
}

static void fit_monitor(int m, const int *cams, size_t nc, const double *tts, size_t nt,
			const struct calmon_opts *o, int want_rc, struct calmon_result *res)
{
	struct vt_err err = { "" };
	struct calmon_view views[32];
	size_t nv = 0;

	for (size_t c = 0; c < nc; c++)
		for (size_t t = 0; t < nt; t++) {
			struct graycode_map map;
			CHECK_OK(decode_view(cams[c], m, tts[t], &map, &err));
			CHECK_OK(calmon_view_from_map(map.u, map.v, map.width, map.height, 2, cams[c],
						      tts[t], &views[nv++], &err));
			graycode_map_free(&map);
		}
	struct rig_monitor init = g_rig.mon[m];
	perturb(&init, 77 + (uint64_t)m);
	int rc = calmon_fit(g_rig.cam, g_rig.n_cameras, &init, views, nv, o, res, &err);
	if (rc != want_rc)
		printf("  calmon_fit: %d (%s), expected %d\n", rc, err.msg, want_rc);
	CHECK(rc == want_rc);
	if (rc)
		printf("  refused: %s\n", err.msg);
	for (size_t i = 0; i < nv; i++)
		calmon_view_free(&views[i]);
}

static void test_back_monitor(void)
{
	static const int cams[] = { 0, 2, 4 };
	static const double tt[] = { 0 };
	struct calmon_result r;
	double eo, en, ep;

	if (!g_ok)
		{ SKIP("no rig"); return; }
	fit_monitor(RIG_BACK, cams, 3, tt, 1, NULL, 0, &r);
	calmon_compare(&r.mon, &g_rig.mon[RIG_BACK], &eo, &en, &ep);
	printf("  back: origin %.3f mm (sigma %.3f), normal %.4f deg (sigma %.4f), pitch %+.4f %% "
	       "(sigma %.4f %%), RMS %.3f px, %zu points, %zu outliers\n",
	       eo, hypot(hypot(r.sigma_origin_mm[0], r.sigma_origin_mm[1]), r.sigma_origin_mm[2]), en,
	       r.sigma_normal_deg, 100 * ep, 100 * r.sigma_pitch_mm / r.mon.pitch_mm, r.rms_px,
	       r.n_used, r.n_outliers);
	CHECK(eo < 1.0);
	CHECK(en < 0.05);
	CHECK(fabs(ep) < 0.001);
	CHECK(r.rms_px < 0.2);
	json_t *j = calmon_result_json(&r);
	CHECK(j && json_real_value(json_object_get(j, "sigma_pitch_mm")) == r.sigma_pitch_mm &&
	      json_array_size(json_object_get(j, "per_camera")) == 3);
	json_decref(j);
}

static void test_bottom_monitor_angles(void)
{
	static const int cams[] = { 2, 4 };
	static const double tt[] = { 0, 120, 240 };
	struct calmon_result r;
	double eo, en, ep;

	if (!g_ok)
		{ SKIP("no rig"); return; }
	fit_monitor(RIG_BOTTOM, cams, 2, tt, 3, NULL, 0, &r);
	calmon_compare(&r.mon, &g_rig.mon[RIG_BOTTOM], &eo, &en, &ep);
	printf("  bottom: origin %.3f mm, normal %.4f deg, pitch %+.4f %%, RMS %.3f px\n", eo, en,
	       100 * ep, r.rms_px);
	CHECK(eo < 1.0);
	CHECK(en < 0.05);
	CHECK(fabs(ep) < 0.001);
}

/* One camera, one place: pitch and distance trade off. Refused, or the datasheet pitch. */
static void test_one_camera(void)
{
	static const int cams[] = { 0 };
	static const double tt[] = { 0 };
	struct calmon_result r;
	struct calmon_opts o = { 0 };
	double eo, en, ep;

	if (!g_ok)
		{ SKIP("no rig"); return; }
	fit_monitor(RIG_BACK, cams, 1, tt, 1, NULL, -VT_ERANGE, &r);
	o.pitch_prior_mm = g_rig.mon[RIG_BACK].pitch_mm;
	fit_monitor(RIG_BACK, cams, 1, tt, 1, &o, 0, &r);
	calmon_compare(&r.mon, &g_rig.mon[RIG_BACK], &eo, &en, &ep);
	printf("  back, camera 0 with the datasheet pitch: origin %.3f mm, normal %.4f deg\n", eo, en);
	CHECK(r.pitch_fixed && r.sigma_pitch_mm == 0 && ep == 0);
	CHECK(eo < 2.0);
	CHECK(en < 0.1);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	setup();
	RUN(test_patterns);
	RUN(test_decode_vs_truth);
	RUN(test_back_monitor);
	RUN(test_bottom_monitor_angles);
	RUN(test_one_camera);
	return check_total_failed_;
}
