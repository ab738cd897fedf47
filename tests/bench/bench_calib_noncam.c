/*
 * bench_calib_noncam — issue 15's non-camera calibration against the simulator's
 * true rig (etc/rig-sim.json, cameras at their own resolution, sensor noise
 * on), each step fed by the one before as in the lab:
 *   response  Debevec–Malik from a ramp's exposure stack (17 exposures);
 *   noise     EMVA 1288 photon transfer from 18 flat-field pairs, with
 *             the fitted response for the linear scale;
 *   monitors  Gray codes + phase shifts (period 32, 8 steps), decoded through
 *             the fitted response; back monitor from every camera at turntable
 *             0, bottom monitor at 0/90/180/270; fitted from a nominal pose off
 *             by the issue's +-10 mm, +-1 deg, +-1 % (seeded);
 *   lights    mirror ball (r 40 mm) at 4 places 150 mm off the axis, 11 arc
 *             angles, from nominal lights off by ~20 mm (seeded).
 * Cameras (intrinsics, poses) are the true ones: the camera calibration
 * (issue 15's board and bundle adjustment) is another module's; its output
 * is what a lab run feeds in here.
 *
 * Usage: bench_calib_noncam [--quick] [--seeds N]. --quick: cameras 0, 2, 4 only,
 * bottom monitor at 2 angles, 6 arc angles. Prints the targets table with
 * the worst value over cameras / monitors / lights and seeds.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/monoclock.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/sim_calib.h"
#include "tests/sim/transport.h"
#include "workers/calib_graycode.h"
#include "workers/calib_lights.h"
#include "workers/calib_monitor.h"
#include "workers/calib_noise.h"
#include "workers/calib_response.h"

#define NEXP 17
#define NPAIR 18
#define MAXV 64

static struct rig g_rig;          /* the truth */
static struct rig_response g_resp[RIG_MAX_CAMERAS]; /* fitted */
static const char *g_cache = ".cache/transport-calib";
static int g_cams[RIG_MAX_CAMERAS], g_ncam;

static double now_s(void)
{
	return (double)mono_ns() * 1e-9;
}

static void die(const char *what, const struct vt_err *err)
{
	fprintf(stderr, "bench_calib_noncam: %s: %s\n", what, err->msg);
	exit(1);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static void frame(const struct transport *tr, const struct pattern *back,
		  const struct pattern *bottom, int light, double t_ms, uint64_t seed,
		  struct vt_image *dn)
{
	struct vt_err err = { "" };
	struct simcal_shot s = { { back, bottom }, light, t_ms, true, seed };

	if (simcal_frame(&g_rig, tr, &s, dn, &err))
		die("frame", &err);
}

static void linear(int cam, const struct vt_image *dn, struct vt_image *lin)
{
	struct vt_err err = { "" };

	if (calresp_linearize(&g_resp[cam], g_rig.cam[cam].bits, dn, lin, &err))
		die("linearise", &err);
}

struct row {
	double worst[4];
};

/* ---- response and noise, per camera ---- */
static void radiometry(double *resp_rms, double *resp_max, double *gain_err, double *rn_err,
		       double *sat_err, double *dark_abs, double *t_resp, double *t_noise)
{
	struct vt_err err = { "" };
	struct pattern ramp_b, ramp_m, white;

	if (pat_parse("ramp:dir=1,0:offset=0:length=960:c0=0.02,0.02,0.02:c1=1,1,1", &ramp_b, &err) ||
	    pat_parse("ramp:dir=1,0:offset=0:length=640:c0=0.02,0.02,0.02:c1=1,1,1", &ramp_m, &err) ||
	    pat_parse("white", &white, &err))
		die("pattern", &err);
	*resp_rms = *resp_max = *gain_err = *rn_err = *sat_err = *dark_abs = 0;
	*t_resp = *t_noise = 0;
	printf("| camera | inv. response RMS | max | sigma (knot) | K DN/e | sigma | read noise e | sigma | saturation e | dark DN |\n");
	printf("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
	for (int ci = 0; ci < g_ncam; ci++) {
		int c = g_cams[ci];
		struct transport tr;
		struct vt_image fr[NEXP];
		double t[NEXP], *dn;
		size_t idx[1000], n;
		struct calresp_result rr;
		const struct rig_camera *cam = &g_rig.cam[c];
		if (simcal_empty_transport(g_cache, &g_rig, c, 0, 16, &tr, &err))
			die("transport", &err);
		for (int j = 0; j < NEXP; j++) {
			t[j] = 0.5 * pow(2, j / 2.0);
			memset(&fr[j], 0, sizeof(fr[j]));
			frame(&tr, &ramp_b, &ramp_m, -1, t[j], rng_hash(100 + (uint64_t)c, (uint64_t)j), &fr[j]);
		}
		double t0 = now_s();
		n = calresp_pick_samples(fr, NEXP, 1000, idx);
		dn = malloc(n * NEXP * sizeof(double));
		for (size_t i = 0; i < n; i++)
			for (int j = 0; j < NEXP; j++)
				dn[i * NEXP + j] = fr[j].data[idx[i] * 3 + 1];
		if (calresp_solve(dn, n, t, NEXP, cam->bits, NULL, &rr, &err))
			die("response", &err);
		*t_resp += now_s() - t0;
		g_resp[c] = rr.response;
		double rms, mx;
		calresp_compare(&rr.response, &cam->response, cam->bits, 0.05, 0.95, &rms, &mx);
		*resp_rms = fmax(*resp_rms, rms);
		*resp_max = fmax(*resp_max, mx);
		free(dn);
		for (int j = 0; j < NEXP; j++)
			img_free(&fr[j]);
		/* flat-field pairs through the fitted response */
		struct vt_image img[2 * NPAIR];
		struct calnoise_pair pr[NPAIR];
		for (int k = 0; k < NPAIR; k++) {
			double tk = 0.02 * pow(1.5, k);
			for (int f = 0; f < 2; f++) {
				memset(&img[2 * k + f], 0, sizeof(img[0]));
				frame(&tr, &white, &white, -1, tk,
				      rng_hash(rng_hash(900 + (uint64_t)c, (uint64_t)k), (uint64_t)f), &img[2 * k + f]);
			}
			pr[k].exposure_ms = tk;
			pr[k].a = &img[2 * k];
			pr[k].b = &img[2 * k + 1];
		}
		struct calnoise_result nr;
		t0 = now_s();
		if (calnoise_solve(pr, NPAIR, cam->bits, 1, &g_resp[c], NULL, &nr, &err))
			die("noise", &err);
		*t_noise += now_s() - t0;
		double K = (double)((1u << cam->bits) - 1) / cam->full_well_e;
		*gain_err = fmax(*gain_err, fabs(nr.gain_dn_per_e / K - 1));
		*rn_err = fmax(*rn_err, fabs(nr.read_noise_e / cam->read_noise_e - 1));
		*sat_err = fmax(*sat_err, fabs(nr.saturation_e / cam->full_well_e - 1));
		*dark_abs = fmax(*dark_abs, fabs(nr.dark_dn));
		printf("| %d | %.3f %% | %.3f %% | %.3f %% | %.5f (true %.5f) | %.5f | %.3f (true %.1f) | %.3f | %.0f (true %.0f) | %.3f |\n",
		       c, 100 * rms, 100 * mx, 100 * rr.sigma_rel, nr.gain_dn_per_e, K, nr.sigma_gain,
		       nr.read_noise_e, cam->read_noise_e, nr.sigma_read_noise, nr.saturation_e,
		       cam->full_well_e, nr.dark_dn);
		for (int i = 0; i < 2 * NPAIR; i++)
			img_free(&img[i]);
		tr_free(&tr);
	}
	printf("\n");
}

/* ---- monitors ---- */
static void perturb_monitor(struct rig_monitor *m, uint64_t seed)
{
	struct rng r;
	rng_seed(&r, seed);
	m->origin = v3_add(m->origin, v3(10 * (2 * rng_uniform(&r) - 1), 10 * (2 * rng_uniform(&r) - 1),
					 10 * (2 * rng_uniform(&r) - 1)));
	struct vec3 ax = v3_norm(v3(rng_normal(&r), rng_normal(&r), rng_normal(&r)));
	double ang = (2 * rng_uniform(&r) - 1) * VT_PI / 180;
	/* Rodrigues on both axes */
	for (int k = 0; k < 2; k++) {
		struct vec3 *v = k ? &m->v_axis : &m->u_axis;
		struct vec3 a = *v;
		*v = v3_add(v3_add(v3_scale(a, cos(ang)), v3_scale(v3_cross(ax, a), sin(ang))),
			    v3_scale(ax, v3_dot(ax, a) * (1 - cos(ang))));
	}
	m->pitch_mm *= 1 + 0.01 * (2 * rng_uniform(&r) - 1);
}

static void monitors(int n_seeds, const double *tts, size_t ntt, double *o_err, double *n_err,
		     double *p_err, double *rms, double *t_fit, double *t_decode)
{
	struct vt_err err = { "" };
	struct calmon_view views[2][MAXV];
	size_t nv[2] = { 0, 0 };
	struct graycode_seq seq[2];

	*o_err = *n_err = *p_err = *rms = *t_decode = 0;
	for (int m = 0; m < 2; m++)
		if (graycode_plan(g_rig.mon[m].width_px, g_rig.mon[m].height_px, 32, 8, &seq[m], &err))
			die("graycode", &err);
	for (int ci = 0; ci < g_ncam; ci++)
		for (size_t ti = 0; ti < ntt; ti++) {
			int c = g_cams[ci];
			struct transport tr;
			if (simcal_empty_transport(g_cache, &g_rig, c, tts[ti], 16, &tr, &err))
				die("transport", &err);
			for (int m = 0; m < 2; m++) {
				if (m == RIG_BACK && ti > 0)
					continue; /* the back monitor does not turn */
				struct vt_image *fr = calloc(seq[m].n_frames, sizeof(*fr));
				for (size_t i = 0; i < seq[m].n_frames; i++) {
					struct pattern p;
					struct vt_image d = { 0 };
					if (graycode_pattern(&seq[m], i, &p, &err))
						die("pattern", &err);
					frame(&tr, m == 0 ? &p : NULL, m == 1 ? &p : NULL, -1, 12,
					      rng_hash(rng_hash(7000 + (uint64_t)c * 10 + (uint64_t)m, (uint64_t)ti), i), &d);
					linear(c, &d, &fr[i]);
					img_free(&d);
				}
				struct graycode_map map;
				double t0 = now_s();
				if (graycode_decode(&seq[m], fr, NULL, &map, &err))
					die("decode", &err);
				*t_decode += now_s() - t0;
				if (map.n_decoded >= 500 && nv[m] < MAXV) {
					if (calmon_view_from_map(map.u, map.v, map.width, map.height, 2, c, tts[ti],
								 &views[m][nv[m]], &err))
						die("view", &err);
					nv[m]++;
				}
				graycode_map_free(&map);
				for (size_t i = 0; i < seq[m].n_frames; i++)
					img_free(&fr[i]);
				free(fr);
			}
			tr_free(&tr);
		}
	printf("| monitor | seed | views | points | origin err mm | sigma mm | normal err deg | sigma deg | pitch err | sigma | RMS px | fit s (median of 3) |\n");
	printf("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
	*t_fit = 0;
	for (int m = 0; m < 2; m++)
		for (int s = 1; s <= n_seeds; s++) {
			struct rig_monitor init = g_rig.mon[m];
			struct calmon_result r;
			double ts[3];
			perturb_monitor(&init, 31 * (uint64_t)s + (uint64_t)m);
			for (int rep = 0; rep < 3; rep++) {
				double t0 = now_s();
				if (calmon_fit(g_rig.cam, g_rig.n_cameras, &init, views[m], nv[m], NULL, &r, &err))
					die("monitor fit", &err);
				ts[rep] = now_s() - t0;
			}
			qsort(ts, 3, sizeof(double), cmp_double);
			*t_fit = fmax(*t_fit, ts[1]);
			double eo, en, ep;
			calmon_compare(&r.mon, &g_rig.mon[m], &eo, &en, &ep);
			*o_err = fmax(*o_err, eo);
			*n_err = fmax(*n_err, en);
			*p_err = fmax(*p_err, fabs(ep));
			*rms = fmax(*rms, r.rms_px);
			printf("| %s | %d | %zu | %zu | %.3f | %.3f | %.4f | %.4f | %+.4f %% | %.4f %% | %.3f | %.2f |\n",
			       g_rig.mon[m].name, s, nv[m], r.n_used, eo,
			       sqrt(r.sigma_origin_mm[0] * r.sigma_origin_mm[0] +
				    r.sigma_origin_mm[1] * r.sigma_origin_mm[1] +
				    r.sigma_origin_mm[2] * r.sigma_origin_mm[2]),
			       en, r.sigma_normal_deg, 100 * ep, 100 * r.sigma_pitch_mm / r.mon.pitch_mm,
			       r.rms_px, ts[1]);
		}
	for (int m = 0; m < 2; m++)
		for (size_t i = 0; i < nv[m]; i++)
			calmon_view_free(&views[m][i]);
	printf("\n");
}

/* ---- lights ---- */
#define BALL_R 40.0
static struct callight_obs g_obs[8192];

static void lights(int n_seeds, int narc, double *dir_err, double *pos_err, double *axis_deg,
		   double *axis_mm, double *t_fit)
{
	struct vt_err err = { "" };
	struct scene *sc = NULL;
	double arc[16], tts[4] = { 0, 90, 180, 270 };
	size_t nobs = 0;

	for (int a = 0; a < narc; a++)
		arc[a] = 240.0 * a / (narc - 1);
	if (simcal_ball_scene(v3(150, 0, BALL_R), BALL_R, 0.9, &sc, &err))
		die("ball", &err);
	for (int p = 0; p < 4; p++)
		for (int ci = 0; ci < g_ncam; ci++) {
			int c = g_cams[ci];
			struct transport tr;
			if (simcal_scene_transport(g_cache, &g_rig, sc, 150000, c, tts[p], 16, narc, arc, &tr, &err))
				die("ball transport", &err);
			double th = tts[p] * VT_PI / 180, circ[3];
			struct vec3 bc = v3(150 * cos(th), 150 * sin(th), BALL_R);
			rig_camera_project(&g_rig.cam[c], bc, &circ[0], &circ[1]);
			circ[2] = 1.3 * BALL_R * g_rig.cam[c].fx / v3_len(v3_sub(bc, g_rig.cam[c].center));
			for (int a = 0; a < narc; a++)
				for (size_t l = 0; l < g_rig.n_lights; l++) {
					struct vt_image d = { 0 }, lin = { 0 };
					double px, py, pk;
					frame(&tr, NULL, NULL, (int)(a * (int)g_rig.n_lights + (int)l), 0.01,
					      rng_hash(rng_hash(300 + (uint64_t)p, (uint64_t)c), (uint64_t)(a * 8) + l), &d);
					linear(c, &d, &lin);
					if (callight_highlight(&lin, circ, 40, 2, &px, &py, &pk) &&
					    nobs < sizeof(g_obs) / sizeof(g_obs[0]))
						g_obs[nobs++] = (struct callight_obs){ p, c, (int)l, arc[a], px, py };
					img_free(&d);
					img_free(&lin);
				}
			tr_free(&tr);
		}
	scene_free(sc);
	printf("| seed | highlights | worst direction deg | worst position mm | start mm | axis tilt deg | sigma | axis offset mm | sigma | RMS mrad | fit s (median of 3) |\n");
	printf("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
	*dir_err = *pos_err = *axis_deg = *axis_mm = *t_fit = 0;
	for (int s = 1; s <= n_seeds; s++) {
		struct rig init = g_rig;
		struct rng g;
		struct callight_result r;
		double ts[3];
		rng_seed(&g, 500 + (uint64_t)s);
		for (size_t l = 0; l < init.n_lights; l++) {
			struct vec3 p = rig_light_position(&g_rig, l, 0);
			/* a nominal place off by up to 20 mm in each coordinate */
			p = v3_add(p, v3(20 * (2 * rng_uniform(&g) - 1), 20 * (2 * rng_uniform(&g) - 1),
					 20 * (2 * rng_uniform(&g) - 1)));
			struct callight_result tmp = { 0 };
			tmp.light[l] = p;
			(void)tmp;
			struct vec3 d = v3_sub(p, v3(0, 0, init.light_arc_z0_mm));
			init.light[l].distance_mm = v3_len(d);
			init.light[l].elevation_deg = asin(d.z / v3_len(d)) * 180 / VT_PI;
			init.light[l].azimuth_deg = atan2(d.y, d.x) * 180 / VT_PI;
		}
		for (int rep = 0; rep < 3; rep++) {
			double t0 = now_s();
			if (callight_fit(&init, g_obs, nobs, 4, BALL_R, &r, &err))
				die("lights fit", &err);
			ts[rep] = now_s() - t0;
		}
		qsort(ts, 3, sizeof(double), cmp_double);
		*t_fit = fmax(*t_fit, ts[1]);
		struct vec3 O = v3(0, 0, 70);
		double wd = 0, wp = 0, st = 0;
		for (size_t l = 0; l < g_rig.n_lights; l++)
			for (int a = 0; a < 11; a++) {
				struct vec3 t = rig_light_position(&g_rig, l, 24.0 * a);
				struct vec3 f = callight_position(&r, (int)l, 24.0 * a);
				struct vec3 dt = v3_norm(v3_sub(t, O)), df = v3_norm(v3_sub(f, O));
				wd = fmax(wd, atan2(v3_len(v3_cross(dt, df)), v3_dot(dt, df)) * 180 / VT_PI);
				wp = fmax(wp, v3_len(v3_sub(f, t)));
				st = fmax(st, v3_len(v3_sub(rig_light_position(&init, l, 24.0 * a), t)));
			}
		double tilt = acos(fmin(1, r.axis_dir.z)) * 180 / VT_PI, off = hypot(r.axis_point.x, r.axis_point.y);
		*dir_err = fmax(*dir_err, wd);
		*pos_err = fmax(*pos_err, wp);
		*axis_deg = fmax(*axis_deg, tilt);
		*axis_mm = fmax(*axis_mm, off);
		printf("| %d | %zu | %.4f | %.2f | %.1f | %.4f | %.4f | %.2f | %.2f | %.3f | %.3f |\n", s, r.n_used,
		       wd, wp, st, tilt, r.sigma_axis_deg, off, r.sigma_axis_mm, r.rms_mrad, ts[1]);
	}
	printf("\n");
}

static const char *pass(double v, double target)
{
	return v <= target ? "yes" : "**NO**";
}

int main(int argc, char **argv)
{
	struct vt_err err = { "" };
	int quick = 0, seeds = 2;

	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--quick"))
			quick = 1;
		else if (!strcmp(argv[i], "--seeds") && i + 1 < argc)
			seeds = atoi(argv[++i]) > 0 ? atoi(argv[i]) : 1;
		else {
			fprintf(stderr, "usage: bench_calib_noncam [--quick] [--seeds N]\n");
			return 2;
		}
	}
	setvbuf(stdout, NULL, _IOLBF, 0);
	if (rig_load("etc/rig-sim.json", &g_rig, &err))
		die("rig", &err);
	mkdir(".cache", 0755);
	mkdir(g_cache, 0755);
	if (quick) {
		int q[] = { 0, 2, 4 };
		g_ncam = 3;
		memcpy(g_cams, q, sizeof(q));
	} else {
		g_ncam = (int)g_rig.n_cameras;
		for (int c = 0; c < g_ncam; c++)
			g_cams[c] = c;
	}
	for (size_t c = 0; c < g_rig.n_cameras; c++)
		g_resp[c] = g_rig.cam[c].response; /* replaced by the fit for the cameras measured */
	printf("## Calibration without the cameras (issue 15): monitors, response, noise, lights vs the true rig\n\n");
	printf("Rig etc/rig-sim.json, %zux%zu, sensor noise on; cameras %s; true camera models as input; %d nominal seed(s).\n\n",
	       g_rig.cam[0].width, g_rig.cam[0].height, quick ? "0, 2, 4" : "0-5", seeds);
	double t0 = now_s(), rr, rm, ge, re, se, da, tr_s, tn_s;
	radiometry(&rr, &rm, &ge, &re, &se, &da, &tr_s, &tn_s);
	double t_rad = now_s() - t0;
	static const double tt_full[] = { 0, 90, 180, 270 }, tt_quick[] = { 0, 120 };
	double oe, ne, pe, mrms, tmf, tmd;
	t0 = now_s();
	monitors(seeds, quick ? tt_quick : tt_full, quick ? 2 : 4, &oe, &ne, &pe, &mrms, &tmf, &tmd);
	double t_mon = now_s() - t0;
	double de, pe2, ad, am, tlf;
	t0 = now_s();
	lights(seeds, quick ? 6 : 11, &de, &pe2, &ad, &am, &tlf);
	double t_li = now_s() - t0;
	printf("| quantity | target | measured (worst) | within | solve s | capture+solve s |\n");
	printf("|---|---|---:|---|---:|---:|\n");
	printf("| monitor origin | <= 1 mm | %.3f mm | %s | %.2f | %.0f |\n", oe, pass(oe, 1), tmf, t_mon);
	printf("| monitor normal | <= 0.05 deg | %.4f deg | %s | | |\n", ne, pass(ne, 0.05));
	printf("| monitor pitch | <= 0.1 %% | %.4f %% | %s | | |\n", 100 * pe, pass(pe, 0.001));
	printf("| monitor reprojection RMS | (reported) | %.3f px | | | |\n", mrms);
	printf("| inverse response RMS, DN 5-95 %% | <= 1 %% | %.3f %% | %s | %.2f | %.0f |\n", 100 * rr, pass(rr, 0.01), tr_s, t_rad);
	printf("| inverse response max, DN 5-95 %% | <= 3 %% | %.3f %% | %s | | |\n", 100 * rm, pass(rm, 0.03));
	printf("| system gain K | <= 3 %% | %.3f %% | %s | %.2f | |\n", 100 * ge, pass(ge, 0.03), tn_s);
	printf("| read noise | <= 5 %% | %.3f %% | %s | | |\n", 100 * re, pass(re, 0.05));
	printf("| saturation capacity | (reported) | %.3f %% | | | |\n", 100 * se);
	printf("| dark level | (reported; true 0) | %.3f DN | | | |\n", da);
	printf("| light direction from the object centre | <= 0.25 deg | %.4f deg | %s | %.2f | %.0f |\n", de, pass(de, 0.25), tlf, t_li);
	printf("| light position | <= 25 mm | %.2f mm | %s | | |\n", pe2, pass(pe2, 25));
	printf("| light turntable axis tilt / offset | (reported; true 0) | %.4f deg / %.2f mm | | | |\n", ad, am);
	printf("\nGray-code decoding took %.1f s in all; solve times are medians of 3 runs.\n", tmd);
	int ok = oe <= 1 && ne <= 0.05 && pe <= 0.001 && rr <= 0.01 && rm <= 0.03 && ge <= 0.03 &&
		 re <= 0.05 && de <= 0.25 && pe2 <= 25;
	return ok ? 0 : 1;
}
