/*
 * test_calib_radiometry — the camera response (our Debevec–Malik solve) and
 * the EMVA 1288 noise (photon transfer) from the simulator's empty rig, with
 * sensor noise on, against the true camera: the response from a ramp's
 * exposure stack (and from 9 of its exposures: 2x apart, or in steps
 * alternating 1:3, which the chain's sets use), the noise from flat-field pairs, a saturated flat field
 * (left out and counted; all saturated is a clear error) and a stack that
 * does not cover the DN range (a clear error).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/sim_calib.h"
#include "tests/unit/check.h"
#include "workers/calib_noise.h"
#include "workers/calib_response.h"

static struct rig g_rig;
static struct transport g_tr;
static struct rig_response g_fit; /* the response as test_response fitted it */
static int g_have_fit;
static int g_ok;

static void setup(void)
{
	struct vt_err err = { "" };

	if (rig_load("etc/rig-sim.json", &g_rig, &err) ||
	    rig_camera_resize(&g_rig.cam[0], 320, 240, &err) ||
	    simcal_empty_transport(NULL, &g_rig, 0, 0, 4, &g_tr, &err)) {
		printf("  %s\n", err.msg);
		return;
	}
	g_ok = 1;
}

static int shoot(const char *spec, double t_ms, uint64_t seed, struct vt_image *dn)
{
	struct vt_err err = { "" };
	struct pattern p;
	struct simcal_shot s = { { NULL, NULL }, -1, t_ms, true, seed };
	int rc;

	if ((rc = pat_parse(spec, &p, &err)))
		return rc;
	s.pat[RIG_BACK] = &p;
	if ((rc = simcal_frame(&g_rig, &g_tr, &s, dn, &err)))
		printf("  %s\n", err.msg);
	return rc;
}

#define NEXP 17

/* |f^-1 / true f^-1 - 1| at DN 8, 24, .. 200 of 4095 (the 8-bit codes there) */
static void low_end(const struct rig_response *fit, double *rms, double *mx)
{
	double s = 0, m = 0, maxdn = 4095;
	int n = 0;

	for (double z = 8; z < 0.05 * maxdn; z += 16, n++) {
		double e = rig_response_inverse(fit, z / maxdn) /
			   rig_response_inverse(&g_rig.cam[0].response, z / maxdn) - 1;
		s += e * e;
		m = fmax(m, fabs(e));
	}
	*rms = sqrt(s / n);
	*mx = m;
}

static void test_response(void)
{
	struct vt_err err = { "" };
	struct vt_image fr[NEXP];
	double t[NEXP], *dn;
	size_t idx[1200], n;
	struct calresp_result r;
	double rms, mx;

	if (!g_ok) {
		SKIP("no rig");
		return;
	}
	for (int j = 0; j < NEXP; j++) {
		t[j] = 0.5 * pow(2, j / 2.0);
		memset(&fr[j], 0, sizeof(fr[j]));
		CHECK_OK(shoot("ramp:dir=1,0:offset=0:length=960:c0=0.02,0.02,0.02:c1=1,1,1", t[j],
			       1000 + (uint64_t)j, &fr[j]));
	}
	n = calresp_pick_samples(fr, NEXP, 1000, idx);
	CHECK(n > 200);
	dn = malloc(n * NEXP * sizeof(double));
	for (size_t i = 0; i < n; i++)
		for (int j = 0; j < NEXP; j++)
			dn[i * NEXP + j] = fr[j].data[idx[i] * 3 + 1];
	CHECK_OK(calresp_solve(dn, n, t, NEXP, g_rig.cam[0].bits, NULL, &r, &err));
	g_fit = r.response;
	g_have_fit = 1;
	calresp_compare(&r.response, &g_rig.cam[0].response, g_rig.cam[0].bits, 0.05, 0.95, &rms, &mx);
	printf("  response: %zu samples x %d exposures: inverse response error RMS %.3f %%, max %.3f %% "
	       "(sigma %.3f %%), residual %.4f\n", n, NEXP, 100 * rms, 100 * mx, 100 * r.sigma_rel,
	       r.rms_residual);
	CHECK(rms < 0.01);
	CHECK(mx < 0.03);
	low_end(&r.response, &rms, &mx);
	printf("  DN 8..200 (below 5 %%): inverse response RMS %.1f %%, max %.1f %%\n", 100 * rms,
	       100 * mx);
	CHECK(rms < 0.1 && mx < 0.25);
	/* 9 of the exposures over the same span: 2x apart (every ratio the same: g is
	 * then free up to a function periodic in log exposure, which the smoothness
	 * term barely sees), or steps alternating 1:3 (0.5 and 1.5 octaves: only a
	 * half-octave period is left, as at 17 exposures) */
	{
		static const int equal[9] = { 0, 2, 4, 6, 8, 10, 12, 14, 16 };
		static const int alt[9] = { 0, 1, 4, 5, 8, 9, 12, 13, 16 };
		double *d9 = malloc(n * 9 * sizeof(double)), t9[9], e_rms[2], e_mx[2];
		for (int w = 0; w < 2; w++) {
			const int *sel = w ? alt : equal;
			for (int j = 0; j < 9; j++)
				t9[j] = t[sel[j]];
			for (size_t i = 0; i < n; i++)
				for (int j = 0; j < 9; j++)
					d9[i * 9 + j] = dn[i * NEXP + sel[j]];
			CHECK_OK(calresp_solve(d9, n, t9, 9, g_rig.cam[0].bits, NULL, &r, &err));
			calresp_compare(&r.response, &g_rig.cam[0].response, g_rig.cam[0].bits, 0.05, 0.95,
					&e_rms[w], &e_mx[w]);
		}
		printf("  9 exposures: 2x apart: RMS %.3f %%, max %.3f %%; steps alternating 1:3: RMS "
		       "%.3f %%, max %.3f %%\n", 100 * e_rms[0], 100 * e_mx[0], 100 * e_rms[1], 100 * e_mx[1]);
		CHECK(e_rms[1] < 0.01 && e_mx[1] < 0.03);
		CHECK(e_rms[1] < e_rms[0]);
		free(d9);
	}
	/* the same stack read as 8-bit codes (a 12-bit camera through RGB8, drivers'
	 * convert(): 16 k + 7.5, stored rounded): clipped pixels sit at 4088, black ones
	 * at 8. With the DN step the hat ends at those codes; without it the clipped
	 * samples pull the top knots and the gauge scales f^-1 (0.81x through scannerd) */
	{
		double *dq = malloc(n * NEXP * sizeof(double)), q_rms[2], q_mx[2];
		struct calresp_opts qo = { 20, 0, 16 };
		for (size_t i = 0; i < n * NEXP; i++)
			dq[i] = floor(dn[i] / 16) * 16 + 8;
		CHECK_OK(calresp_solve(dq, n, t, NEXP, g_rig.cam[0].bits, NULL, &r, &err));
		calresp_compare(&r.response, &g_rig.cam[0].response, g_rig.cam[0].bits, 0.05, 0.95,
				&q_rms[0], &q_mx[0]);
		CHECK_OK(calresp_solve(dq, n, t, NEXP, g_rig.cam[0].bits, &qo, &r, &err));
		calresp_compare(&r.response, &g_rig.cam[0].response, g_rig.cam[0].bits, 0.05, 0.95,
				&q_rms[1], &q_mx[1]);
		printf("  8-bit codes: as 12-bit DN: RMS %.3f %%, max %.3f %%; with DN step 16: RMS "
		       "%.3f %%, max %.3f %%\n", 100 * q_rms[0], 100 * q_mx[0], 100 * q_rms[1],
		       100 * q_mx[1]);
		CHECK(q_rms[1] < 0.01 && q_mx[1] < 0.03);
		/* the dark end, below 5 %: where an envmatte sweep's mostly black frames sit.
		 * A straight ln f^-1 extrapolated there gave 3x the true f^-1 at code 24 */
		double l_rms, l_mx;
		low_end(&r.response, &l_rms, &l_mx);
		printf("  8-bit codes 8..200 (below 5 %%): inverse response RMS %.1f %%, max %.1f %%\n",
		       100 * l_rms, 100 * l_mx);
		CHECK(l_rms < 0.1 && l_mx < 0.25);
		CHECK(q_rms[0] > 3 * q_rms[1]);
		qo.dn_step = 1000; /* not a step of a 12-bit camera */
		CHECK(calresp_solve(dq, n, t, NEXP, g_rig.cam[0].bits, &qo, &r, &err) == -VT_ERANGE);
		free(dq);
	}
	/* too short a stack: DN 95 % never reached */
	for (size_t i = 0; i < n; i++)
		for (int j = 0; j < 4; j++)
			dn[i * 4 + j] = dn[i * NEXP + j];
	CHECK(calresp_solve(dn, n, t, 4, g_rig.cam[0].bits, NULL, &r, &err) == -VT_ERANGE);
	printf("  short stack: %s\n", err.msg);
	free(dn);
	for (int j = 0; j < NEXP; j++)
		img_free(&fr[j]);
}

#define NPAIR 18

/* Flat-field pairs at exposures t0 * 1.5^k, raw DN. */
static int pairs(double t0, size_t np, struct vt_image *img, struct calnoise_pair *p)
{
	for (size_t k = 0; k < np; k++) {
		double t = t0 * pow(1.5, (double)k);
		for (int f = 0; f < 2; f++) {
			memset(&img[2 * k + f], 0, sizeof(img[0]));
			if (shoot("white", t, rng_hash(5000 + k, (uint64_t)f), &img[2 * k + f]))
				return -1;
		}
		p[k].exposure_ms = t;
		p[k].a = &img[2 * k];
		p[k].b = &img[2 * k + 1];
	}
	return 0;
}

static void test_noise(void)
{
	struct vt_err err = { "" };
	struct vt_image img[2 * NPAIR];
	struct calnoise_pair p[NPAIR];
	struct calnoise_result r;
	const struct rig_camera *c = &g_rig.cam[0];

	if (!g_ok) {
		SKIP("no rig");
		return;
	}
	/* 0.02 ms .. 0.02 * 1.5^17 = 20 ms: the last pairs saturate */
	CHECK_OK(pairs(0.02, NPAIR, img, p));
	double K = (double)((1u << c->bits) - 1) / c->full_well_e;
	/* through the response test_response fitted (what a lab has), then the true one */
	for (int use_true = !g_have_fit; use_true < 2; use_true++) {
	CHECK_OK(calnoise_solve(p, NPAIR, c->bits, 1, use_true ? &c->response : &g_fit, NULL, &r, &err));
	printf("  noise (%s response): K %.5f DN/e (true %.5f, sigma %.5f), read noise %.3f e (true %.1f, sigma %.3f), "
	       "saturation %.0f e (true %.0f), dark %.3f DN (sigma %.3f); %zu pairs, %zu saturated\n",
	       use_true ? "true" : "fitted", r.gain_dn_per_e, K, r.sigma_gain, r.read_noise_e,
	       c->read_noise_e, r.sigma_read_noise, r.saturation_e, c->full_well_e, r.dark_dn,
	       r.sigma_dark, r.n_pairs, r.n_saturated);
	CHECK(fabs(r.gain_dn_per_e / K - 1) < 0.03);
	CHECK(fabs(r.read_noise_e / c->read_noise_e - 1) < 0.05);
	CHECK(r.saturation_seen && fabs(r.saturation_e / c->full_well_e - 1) < 0.03);
	CHECK(fabs(r.dark_dn) < 3);
	CHECK(r.n_saturated >= 1 && r.n_saturated <= 3);
	/* the sensitivity: the flat field is the back monitor's full white */
	double e_ms = c->e_per_radiance_ms * g_rig.mon[RIG_BACK].max_radiance;
	printf("  sensitivity: %.1f e/ms under the flat field (true %.1f, sigma %.1f)\n", r.e_per_ms, e_ms,
	       r.sigma_e_per_ms);
	CHECK(fabs(r.e_per_ms / e_ms - 1) < 0.02 && r.sigma_e_per_ms > 0 && r.sigma_e_per_ms < 0.02 * e_ms);
	}
	/* the same frames through an 8-bit pixel format, as drivers/camera_aravis.c hands
	 * them on (16-DN codes, half a step added back): the variance carries 16^2 / 12
	 * of quantisation, which dn_step 16 takes off again */
	{
		struct vt_image q[2 * NPAIR];
		struct calnoise_pair pq[NPAIR];
		struct calnoise_result r1, r16;
		double step = ldexp(1.0, c->bits - 8);
		for (size_t i = 0; i < 2 * NPAIR; i++) {
			memset(&q[i], 0, sizeof(q[i]));
			CHECK_OK(img_alloc(&q[i], img[i].width, img[i].height, img[i].channels, &err));
			for (size_t k = 0; q[i].data && k < img_count(&img[i]); k++)
				q[i].data[k] = (float)(floor(img[i].data[k] / step) * step + (step - 1) / 2);
		}
		for (size_t k = 0; k < NPAIR; k++) {
			pq[k] = p[k];
			pq[k].a = &q[2 * k];
			pq[k].b = &q[2 * k + 1];
		}
		CHECK_OK(calnoise_solve(pq, NPAIR, c->bits, 1, &c->response, NULL, &r1, &err));
		CHECK_OK(calnoise_solve(pq, NPAIR, c->bits, step, &c->response, NULL, &r16, &err));
		printf("  8-bit frames (DN step %.0f): dn_step 1: K %.5f, read noise %.3f e; dn_step %.0f: "
		       "K %.5f, read noise %.3f e (true %.5f, %.1f e)\n",
		       step, r1.gain_dn_per_e, r1.read_noise_e, step, r16.gain_dn_per_e, r16.read_noise_e,
		       K, c->read_noise_e);
		CHECK(fabs(r16.read_noise_e - c->read_noise_e) < fabs(r1.read_noise_e - c->read_noise_e));
		CHECK(fabs(r16.gain_dn_per_e / K - 1) < 0.03);
		for (size_t i = 0; i < 2 * NPAIR; i++)
			img_free(&q[i]);
	}
	json_t *j = calnoise_rig_block(&r, c->bits);
	CHECK(j && json_real_value(json_object_get(j, "K_dn_per_e")) == r.gain_dn_per_e &&
	      json_real_value(json_object_get(j, "saturation_dn")) == r.clip_dn);
	json_decref(j);
	struct rig_noise rn;
	calnoise_to_rig_noise(&r, c->bits, &rn);
	CHECK(rn.K_dn_per_e == r.gain_dn_per_e && rn.read_noise_e == r.read_noise_e &&
	      rn.dark_dn >= 0 && rn.saturation_dn == r.clip_dn && !strcmp(rn.source, "emva1288"));
	/* every pair saturated: refused, naming it */
	struct vt_image sat[6];
	struct calnoise_pair ps[3];
	CHECK_OK(pairs(25, 3, sat, ps));
	CHECK(calnoise_solve(ps, 3, c->bits, 1, &c->response, NULL, &r, &err) == -VT_ERANGE);
	for (int i = 0; i < 6; i++)
		img_free(&sat[i]);
	CHECK(strstr(err.msg, "saturated") != NULL);
	printf("  saturated flat fields: %s\n", err.msg);
	for (int i = 0; i < 2 * NPAIR; i++)
		img_free(&img[i]);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	setup();
	RUN(test_response);
	RUN(test_noise);
	tr_free(&g_tr);
	return check_total_failed_;
}
