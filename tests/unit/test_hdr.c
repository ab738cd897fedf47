/*
 * workers/hdr: the inverse-variance merge on synthetic brackets with known
 * noise — its weights, the variance it reports (against the spread over
 * thousands of noisy copies of one radiance), a pixel valid in one exposure
 * only, saturated in all, dark in all, a camera with a dark level and a
 * 12-bit and an 8-bit camera.
 */
#include "tests/unit/check.h"

#include <math.h>

#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/sensor.h"
#include "workers/hdr.h"

#define NPX 4000
static const double bracket[4] = { 2, 8, 32, 128 };

static struct rig rig;

/* Bracket of NPX copies of radiance L through scansim's sensor (noise on). */
static void expose_flat(const struct rig_camera *cam, double L, uint64_t seed,
			struct vt_image dn[4], struct hdr_exposure ex[4])
{
	struct vt_image in;
	struct vt_err err = { "" };

	CHECK_OK(img_alloc(&in, NPX / 40, 40, 3, &err));
	for (size_t i = 0; i < img_count(&in); i++)
		in.data[i] = (float)L;
	for (int e = 0; e < 4; e++) {
		struct sensor_shot s = { .exposure_ms = bracket[e], .gain = 1, .noise = true,
					 .seed = rng_hash(seed, (uint64_t)e) };
		CHECK_OK(sensor_expose(cam, &in, &s, &dn[e], &err));
		ex[e] = (struct hdr_exposure){ &dn[e], bracket[e], 1 };
	}
	img_free(&in);
}

struct stats {
	double mean, var_emp, var_rep; /* channel 0 over the pixels */
};

static void merge_stats(const struct rig_camera *cam, const struct hdr_exposure *ex,
			enum hdr_weighting wt, struct stats *st)
{
	struct vt_image L = { 0 }, V = { 0 }, F = { 0 };
	struct hdr_opts o = { .z_lo = 0.02, .z_hi = 0.98, .weighting = wt };
	struct vt_err err = { "" };
	double s = 0, s2 = 0, sv = 0;
	size_t n;

	CHECK_OK(hdr_merge_var(cam, ex, 4, &o, &L, &V, &F, &err));
	n = L.width * L.height;
	for (size_t p = 0; p < n; p++) {
		s += L.data[3 * p];
		sv += V.data[3 * p];
	}
	st->mean = s / (double)n;
	for (size_t p = 0; p < n; p++)
		s2 += (L.data[3 * p] - st->mean) * (L.data[3 * p] - st->mean);
	st->var_emp = s2 / (double)(n - 1);
	st->var_rep = sv / (double)n;
	img_free(&L);
	img_free(&V);
	img_free(&F);
}

/* The reported variance is the spread's within 10 %, the mean unbiased; fewer noise than the hat. */
static void check_honest(const struct rig_camera *cam, const double *Ls, size_t nL,
			 uint64_t seed)
{
	for (size_t k = 0; k < nL; k++) {
		struct vt_image dn[4];
		struct hdr_exposure ex[4];
		struct stats iv, hat;
		expose_flat(cam, Ls[k], seed + k, dn, ex);
		merge_stats(cam, ex, HDR_WEIGHT_VARIANCE, &iv);
		merge_stats(cam, ex, HDR_WEIGHT_HAT, &hat);
		double ratio = iv.var_emp / iv.var_rep;
		double bias = (iv.mean - Ls[k]) / sqrt(iv.var_emp / NPX);
		printf("  %2d-bit L %-7g rel.sd %.2e  spread/reported %.3f  bias %+.1f sd  hat var / iv var %.2f\n",
		       cam->bits, Ls[k], sqrt(iv.var_emp) / Ls[k], ratio, bias,
		       hat.var_emp / iv.var_emp);
		CHECK(ratio > 0.9 && ratio < 1.1);
		/* unbiased within the quantisation of the half-tone-free sensor: 5 sd of the mean */
		CHECK(fabs(bias) < 5 || fabs(iv.mean / Ls[k] - 1) < 1e-3);
		CHECK(hat.var_emp >= 0.98 * iv.var_emp);
		for (int e = 0; e < 4; e++)
			img_free(&dn[e]);
	}
}

static void test_honest_12bit(void)
{
	static const double Ls[] = { 2e-3, 0.03, 0.3, 1.0, 5.0 };

	CHECK(rig.cam[0].bits == 12);
	check_honest(&rig.cam[0], Ls, sizeof(Ls) / sizeof(Ls[0]), 11);
}

static void test_honest_8bit(void)
{
	struct rig_camera cam = rig.cam[0];
	static const double Ls[] = { 0.03, 0.3, 3.0 };

	cam.bits = 8;
	cam.noise.K_dn_per_e = 255 / cam.full_well_e; /* the same sensor, 8-bit output */
	cam.noise.saturation_dn = 255;
	check_honest(&cam, Ls, sizeof(Ls) / sizeof(Ls[0]), 21);
}

/*
 * Radiance at and just above the sensor's floor: 0, 1.5 and 4.6 electrons in
 * the longest exposure (read noise 4), through scansim's sensor, which clips
 * at DN 0. A sample at the floor is censored; the merge takes it as its
 * conditional mean under the noise model, so the mean stays unbiased (taking
 * such samples as 0 or dropping them put a black pixel ~0.3 sd high: the black
 * frame every sweep is less) and the reported variance is the spread's
 * (within 20 % at 0, where the weights at each pixel's own estimate, above
 * the truth in half of them, see a little more noise than there is).
 */
static void test_floor_censored(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	static const double e_long[] = { 0, 1.5, 4.6 };
	double a = cam->e_per_radiance_ms * bracket[3];

	for (size_t k = 0; k < 3; k++) {
		struct vt_image dn[4];
		struct hdr_exposure ex[4];
		struct stats iv;
		double L = e_long[k] / a, sd1 = sqrt(e_long[k] + cam->read_noise_e * cam->read_noise_e) / a;
		expose_flat(cam, L, 91 + k, dn, ex);
		merge_stats(cam, ex, HDR_WEIGHT_VARIANCE, &iv);
		double bias = (iv.mean - L) / sqrt(iv.var_emp / NPX);
		printf("  floor: %.1f e- in the longest: bias %+.2f sd of the mean (%+.3f sample sd), spread/reported %.3f\n",
		       e_long[k], bias, (iv.mean - L) / sd1, iv.var_emp / iv.var_rep);
		CHECK(fabs(iv.mean - L) < 0.05 * sd1);
		CHECK(iv.var_emp / iv.var_rep > 0.8 && iv.var_emp / iv.var_rep < 1.2);
		for (int e = 0; e < 4; e++)
			img_free(&dn[e]);
	}
}

/*
 * Near the floor the merge keeps each tuple of samples' result (few tuples
 * occur there): every pixel of a dim, noisy bracket merges to the same
 * values, bit for bit, as that pixel merged alone (a 1x1 image, which
 * neither tabulates the response nor keeps results).
 */
static void test_kept_results(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	struct vt_image dn[4], L = { 0 }, V = { 0 }, F = { 0 };
	struct hdr_exposure ex[4];
	struct vt_err err = { "" };
	size_t bad = 0;

	expose_flat(cam, 1.5 / (cam->e_per_radiance_ms * bracket[3]), 61, dn, ex);
	CHECK_OK(hdr_merge_var(cam, ex, 4, NULL, &L, &V, &F, &err));
	for (size_t p = 0; p < NPX; p += 7) {
		struct vt_image d1[4], L1 = { 0 }, V1 = { 0 }, F1 = { 0 };
		struct hdr_exposure e1[4];
		for (int e = 0; e < 4; e++) {
			CHECK_OK(img_alloc(&d1[e], 1, 1, 3, &err));
			for (int c = 0; c < 3; c++)
				d1[e].data[c] = dn[e].data[p * 3 + c];
			e1[e] = (struct hdr_exposure){ &d1[e], bracket[e], 1 };
		}
		CHECK_OK(hdr_merge_var(cam, e1, 4, NULL, &L1, &V1, &F1, &err));
		for (int c = 0; c < 3; c++)
			bad += L1.data[c] != L.data[p * 3 + c] || V1.data[c] != V.data[p * 3 + c];
		bad += F1.data[0] != F.data[p];
		for (int e = 0; e < 4; e++)
			img_free(&d1[e]);
		img_free(&L1);
		img_free(&V1);
		img_free(&F1);
	}
	printf("  kept results: %zu values (L, V by channel, flags) of %d pixels differ from the pixel merged alone\n", bad,
	       (NPX + 6) / 7);
	CHECK(bad == 0);
	for (int e = 0; e < 4; e++)
		img_free(&dn[e]);
	img_free(&L);
	img_free(&V);
	img_free(&F);
}

/* Poisson(mean) + read noise, by inversion below 30 electrons. */
/* the simulator's own draw (shot + read noise), so the merge is judged on the sensor's noise */
static double draw_e(struct rng *r, double mean, double read)
{
	return sensor_electrons(r, mean, read);
}

/*
 * A linear 12-bit camera with a dark level and its own gain, exposed by this
 * test rather than scansim: the merge honours every field of the noise block.
 */
static void test_dark_level_and_gain(void)
{
	struct rig_camera cam = rig.cam[0];
	struct vt_err err = { "" };
	static const double Ls[] = { 0.01, 0.2, 2.0 };

	snprintf(cam.response.kind, sizeof(cam.response.kind), "linear");
	cam.noise = (struct rig_noise){ .K_dn_per_e = 0.5, .read_noise_e = 6, .dark_dn = 100,
					.saturation_dn = 4000 };
	for (size_t k = 0; k < 3; k++) {
		struct vt_image dn[4];
		struct hdr_exposure ex[4];
		struct stats iv;
		for (int e = 0; e < 4; e++) {
			struct rng r;
			rng_seed(&r, 77 + k * 4 + (uint64_t)e);
			CHECK_OK(img_alloc(&dn[e], NPX / 40, 40, 3, &err));
			double mu = Ls[k] * cam.e_per_radiance_ms * bracket[e];
			for (size_t i = 0; i < img_count(&dn[e]); i++) {
				double d = nearbyint(100 + 0.5 * draw_e(&r, mu, 6));
				dn[e].data[i] = (float)(d < 0 ? 0 : d > 4000 ? 4000 : d);
			}
			ex[e] = (struct hdr_exposure){ &dn[e], bracket[e], 1 };
		}
		merge_stats(&cam, ex, HDR_WEIGHT_VARIANCE, &iv);
		printf("  dark 100 DN, K 0.5: L %g spread/reported %.3f mean/L %.5f\n", Ls[k],
		       iv.var_emp / iv.var_rep, iv.mean / Ls[k]);
		CHECK(iv.var_emp / iv.var_rep > 0.9 && iv.var_emp / iv.var_rep < 1.1);
		CHECK_NEAR(iv.mean / Ls[k], 1, 5 * sqrt(iv.var_emp / NPX) / Ls[k] + 1e-4);
		for (int e = 0; e < 4; e++)
			img_free(&dn[e]);
	}
}

/*
 * Noiseless single pixels: the weights are what the model says. Pixel 0 is
 * valid in the shortest exposure only, 1 saturated in all, 2 black, 3 valid
 * in all four (weights ~ exposure time where shot noise rules).
 */
static void test_weights(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	struct vt_image in, dn[4], L = { 0 }, V = { 0 }, F = { 0 };
	struct hdr_exposure ex[4];
	struct vt_err err = { "" };
	const double rad[4] = { 3.0, 1e3, 0, 0.004 };

	CHECK_OK(img_alloc(&in, 4, 1, 3, &err));
	for (int p = 0; p < 4; p++)
		for (int c = 0; c < 3; c++)
			in.data[p * 3 + c] = (float)rad[p];
	for (int e = 0; e < 4; e++) {
		struct sensor_shot s = { .exposure_ms = bracket[e], .gain = 1, .noise = false };
		CHECK_OK(sensor_expose(cam, &in, &s, &dn[e], &err));
		ex[e] = (struct hdr_exposure){ &dn[e], bracket[e], 1 };
	}
	CHECK_OK(hdr_merge_var(cam, ex, 4, NULL, &L, &V, &F, &err));
	/* valid in the 2 ms exposure only: its value, its variance */
	CHECK(dn[1].data[0] >= 0.98 * 4095 && dn[0].data[0] < 0.98 * 4095);
	double L0 = rig_response_inverse(&cam->response, dn[0].data[0] / 4095.0) *
		    cam->full_well_e / (cam->e_per_radiance_ms * 2);
	CHECK_NEAR(L.data[0], L0, 1e-5 * L0);
	CHECK_NEAR(L.data[0], 3.0, 3e-3);
	double v0 = hdr_sample_variance(cam, 2, 1, dn[0].data[0], L.data[0]);
	CHECK_NEAR(V.data[0], v0, 1e-5 * v0);
	/* shot noise dominates there: v ~ L / a */
	CHECK_NEAR(v0, 3.0 / (cam->e_per_radiance_ms * 2), 0.05 * v0);
	CHECK(F.data[0] == HDR_OK);
	/* saturated in all: the lower bound, variance its square, flagged */
	double sat = cam->full_well_e / (cam->e_per_radiance_ms * 2);
	CHECK_NEAR(L.data[3], sat, 1e-5 * sat);
	CHECK_NEAR(V.data[3], sat * sat, 1e-3 * sat * sat);
	CHECK(F.data[1] == HDR_SATURATED);
	/* black in all: at the floor everywhere, the censored mean at 0 (within
	 * one read-noise sd of the longest exposure below 0), a finite positive
	 * variance below that sd's square, flagged dark */
	double sd_long = cam->read_noise_e / (cam->e_per_radiance_ms * bracket[3]);
	CHECK(L.data[6] < 0 && L.data[6] > -sd_long);
	CHECK(V.data[6] > 0 && V.data[6] < sd_long * sd_long && isfinite(V.data[6]));
	CHECK(F.data[2] == HDR_DARK);
	/* valid in all four: the inverse-variance mean of the four, and
	 * 1 / sum(1/v_i); the longest exposure carries the most weight */
	double num = 0, den = 0, w[4];
	for (int e = 0; e < 4; e++) {
		double z = dn[e].data[9] / 4095.0;
		CHECK(z > 0 && z < 0.98);
		double Le = rig_response_inverse(&cam->response, z) * cam->full_well_e /
			    (cam->e_per_radiance_ms * bracket[e]);
		w[e] = 1 / hdr_sample_variance(cam, bracket[e], 1, dn[e].data[9], L.data[9]);
		num += w[e] * Le;
		den += w[e];
	}
	CHECK(w[3] > w[2] && w[2] > w[1] && w[1] > w[0]);
	CHECK_NEAR(L.data[9], num / den, 1e-4 * L.data[9]);
	CHECK_NEAR(V.data[9], 1 / den, 1e-3 / den);
	/* the hat merge reports its own (larger) variance for the same samples */
	struct vt_image Lh = { 0 }, Vh = { 0 };
	struct hdr_opts o = { .weighting = HDR_WEIGHT_HAT };
	CHECK_OK(hdr_merge_var(cam, ex, 4, &o, &Lh, &Vh, NULL, &err));
	CHECK(Vh.data[9] > V.data[9]);
	img_free(&Lh);
	img_free(&Vh);
	for (int e = 0; e < 4; e++)
		img_free(&dn[e]);
	img_free(&in);
	img_free(&L);
	img_free(&V);
	img_free(&F);
}

static void test_bad_limits(void)
{
	struct vt_image dn, L = { 0 };
	struct hdr_exposure ex;
	struct hdr_opts o = { .z_lo = 0.5, .z_hi = 0.4 };
	struct vt_err err = { "" };

	CHECK_OK(img_alloc(&dn, 2, 2, 3, &err));
	ex = (struct hdr_exposure){ &dn, 1, 1 };
	CHECK(hdr_merge_var(&rig.cam[0], &ex, 1, &o, &L, NULL, NULL, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "z_lo") != NULL);
	img_free(&dn);
}

int main(int argc, char **argv)
{
	struct vt_err err = { "" };

	check_init(argc, argv);
	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		printf("rig: %s\n", err.msg);
		return 1;
	}
	RUN(test_weights);
	RUN(test_honest_12bit);
	RUN(test_honest_8bit);
	RUN(test_dark_level_and_gain);
	RUN(test_floor_censored);
	RUN(test_kept_results);
	RUN(test_bad_limits);
	return check_done();
}
