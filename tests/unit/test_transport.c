/*
 * The virtual rig's transport: frames summed from the transport equal a
 * direct trace; energy is conserved; true alpha matches analytic disc
 * coverage; transport.bin round-trips and refuses damage; the sensor and the
 * HDR merge behave as their models say.
 */
#include "tests/unit/check.h"

#include <stdint.h>

#include "lib/pattern.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/scene.h"
#include "tests/sim/sensor.h"
#include "tests/sim/transport.h"
#include "tests/sim/truth.h"
#include "workers/hdr.h"

static struct rig rig;

static struct scene *load_scene(const char *name)
{
	char path[256];
	struct scene *s = NULL;
	struct vt_err err = { "" };

	snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", name);
	if (scene_load(path, &s, &err)) {
		printf("  %s\n", err.msg);
		check_failed_ = 1;
	}
	return s;
}

static void small_rig(struct rig *r, int cam, size_t w, size_t h)
{
	*r = rig;
	rig_camera_resize(&r->cam[cam], w, h, NULL);
}

static void compare_synth_direct(const char *scene_name, int cam, double tt, int light)
{
	struct scene *scene = load_scene(scene_name);
	struct rig r;
	struct transport tr;
	struct pattern pb, pbot;
	struct vt_image mb, mbot, synth, direct;
	struct vt_err err = { "" };
	double arcs[2] = { 0, 24 };
	float levels[2 * 4 * 3] = { 0 };

	if (!scene)
		return;
	small_rig(&r, cam, 64, 48);
	struct tr_opts o = { .spp = 4, .spp_edge = 16, .seed = 7, .n_arc = 2, .arc_deg = arcs,
			     .object_present = true };
	CHECK_OK(tr_compute(&r, scene, cam, tt, &o, &tr, &err));
	CHECK_OK(pat_parse("sweep:dir=0.7071,0.7071:offset=600:sigma=40", &pb, &err));
	CHECK_OK(pat_parse("sinusoid:wavelength=30:dir=0.6,0.8:c0=0.1,0.2,0.3:c1=1,0.9,0.8", &pbot, &err));
	CHECK_OK(pat_render(&pb, r.mon[0].width_px, r.mon[0].height_px, &mb, &err));
	CHECK_OK(pat_render(&pbot, r.mon[1].width_px, r.mon[1].height_px, &mbot, &err));
	if (light >= 0)
		for (int c = 0; c < 3; c++)
			levels[(4 + light) * 3 + c] = 0.5f + 0.2f * (float)c; /* arc 24 deg */
	const struct vt_image *const mon[2] = { &mb, &mbot };
	CHECK_OK(img_alloc(&synth, 64, 48, 3, &err));
	CHECK_OK(tr_synthesize(&tr, mon, levels, &synth, 0, &err));
	CHECK_OK(tr_render_direct(&r, scene, cam, tt, &o, mon, levels, &direct, &err));
	double worst = 0, sum = 0;
	for (size_t i = 0; i < img_count(&synth); i++) {
		double d = fabs(synth.data[i] - direct.data[i]) / (1e-3 + fabs(direct.data[i]));
		worst = fmax(worst, d);
		sum += direct.data[i];
	}
	CHECK(worst < 1e-4); /* float accumulation of the merged samples */
	CHECK(sum > 0);      /* the frame is not black */
	printf("  %s: synth vs direct worst relative difference %.2g, %.2f samples/px\n", scene_name,
	       worst, (double)tr.n_samples / (64.0 * 48));
	img_free(&mb);
	img_free(&mbot);
	img_free(&synth);
	img_free(&direct);
	tr_free(&tr);
	scene_free(scene);
}

static void test_synth_equals_direct(void)
{
	compare_synth_direct("glass-sphere", 0, 0, -1);
	compare_synth_direct("beer", 4, 30, 1);
	compare_synth_direct("mug", 2, 90, 2);
}

static void test_energy_bound(void)
{
	static const char *const scenes[] = { "glass-sphere", "mirror-ball", "wine-glass",
					      "beer", "mug", "frosted" };
	for (size_t s = 0; s < 6; s++) {
		struct scene *scene = load_scene(scenes[s]);
		struct rig r;
		struct transport tr;
		if (!scene)
			continue;
		small_rig(&r, 5, 48, 36);
		struct tr_opts o = { .spp = 4, .spp_edge = 4, .seed = 3, .object_present = true };
		CHECK_OK(tr_compute(&r, scene, 5, 15, &o, &tr, NULL));
		double worst = 0;
		for (size_t p = 0; p < (size_t)tr.width * tr.height; p++) {
			double tot = 0;
			for (uint64_t i = tr.offset[p]; i < tr.offset[p + 1]; i++) {
				const struct tr_sample *x = &tr.sample[i];
				if ((x->target >> TR_KIND_SHIFT) == TR_LIGHT)
					continue;
				tot += fmax(x->w[0], fmax(x->w[1], x->w[2]));
				CHECK(x->w[0] >= 0 && x->w[1] >= 0 && x->w[2] >= 0);
			}
			worst = fmax(worst, tot);
		}
		if (!(worst <= 1 + 1e-5))
			printf("  %s: a pixel transports %.6f of the monitors' light\n", scenes[s], worst);
		CHECK(worst <= 1 + 1e-5);
		tr_free(&tr);
		scene_free(scene);
	}
}

/*
 * Coverage of pixel (px, py) by the silhouette of a sphere (centre S, radius
 * rad) seen by a distortion-free pinhole: the ray through image point (x, y)
 * meets the sphere iff (s.d)^2 >= (|s|^2 - rad^2)|d|^2, a quadratic in x for
 * each row y. Integrated over y by the midpoint rule on 4000 rows, exactly
 * in x: independent of the tracer.
 */
static double disc_coverage(const struct rig_camera *c, struct vec3 S, double rad, size_t px,
			    size_t py)
{
	struct vec3 s = v3_sub(S, c->center);
	double k = v3_dot(s, s) - rad * rad, acc = 0;
	const int rows = 4000;
	struct vec3 A = m3_apply_t(&c->R, v3(1 / c->fx, 0, 0));

	for (int j = 0; j < rows; j++) {
		double y = (double)py + (j + 0.5) / rows;
		struct vec3 B = m3_apply_t(&c->R, v3(-c->cx / c->fx, (y - c->cy) / c->fy, 1));
		double sa = v3_dot(s, A), sb = v3_dot(s, B);
		double qa = sa * sa - k * v3_dot(A, A), qb = 2 * sa * sb - 2 * k * v3_dot(A, B),
		       qc = sb * sb - k * v3_dot(B, B), disc = qb * qb - 4 * qa * qc;
		if (disc <= 0 || qa >= 0)
			continue;
		double x1 = (-qb + sqrt(disc)) / (2 * qa), x2 = (-qb - sqrt(disc)) / (2 * qa);
		if (x1 > x2) {
			double t = x1;
			x1 = x2;
			x2 = t;
		}
		double lo = fmax(x1, (double)px), hi = fmin(x2, (double)px + 1);
		if (hi > lo)
			acc += hi - lo;
	}
	return acc / rows;
}

static void test_rim_alpha(void)
{
	struct scene *scene = load_scene("glass-sphere");
	struct rig r;
	struct vt_image alpha;
	int n = 0;
	double worst = 0;

	if (!scene)
		return;
	small_rig(&r, 0, 160, 120);
	memset(r.cam[0].dist, 0, sizeof(r.cam[0].dist));
	CHECK_OK(truth_alpha(&r, scene, 0, 0, NULL, &alpha, NULL));
	for (size_t y = 0; y < 120; y++)
		for (size_t x = 0; x < 160; x++) {
			double a = alpha.data[y * 160 + x];
			double e = disc_coverage(&r.cam[0], v3(0, 0, 45), 40, x, y);
			if (e > 0.002 && e < 0.998) {
				n++;
				worst = fmax(worst, fabs(a - e));
			} else {
				CHECK_NEAR(a, e, 2e-3); /* inside and outside too */
			}
		}
	printf("  %d rim pixels, worst |alpha - analytic coverage| = %.2g\n", n, worst);
	CHECK(n > 50);
	CHECK(worst <= 1e-3);
	img_free(&alpha);
	scene_free(scene);
}

/*
 * truth_object_mask: seen from camera 0, the beer's foam is a band of the
 * pixels whose rays meet the glass, in its upper part (smaller image y); no
 * pixel outside the object is in either; a name no object has gives none.
 */
static void test_object_mask(void)
{
	struct scene *scene = load_scene("beer");
	struct rig r;
	struct vt_image alpha, env;
	struct vt_err err = { "" };
	const size_t W = 80, H = 60;
	uint8_t foam[80 * 60], glass[80 * 60];

	if (!scene)
		return;
	small_rig(&r, 0, W, H);
	CHECK_OK(truth_alpha(&r, scene, 0, 0, NULL, &alpha, NULL));
	CHECK_OK(img_alloc(&env, 16, 8, 3, &err));
	long nf = truth_object_mask(&r.cam[0], scene, 0, &env, "foam", foam, &err);
	long ng = truth_object_mask(&r.cam[0], scene, 0, &env, "glass", glass, &err);
	size_t n_obj = 0, outside = 0;
	double yf = 0, yg = 0;
	for (size_t p = 0; p < W * H; p++) {
		n_obj += alpha.data[p] > 0;
		outside += (foam[p] || glass[p]) && alpha.data[p] == 0;
		yf += foam[p] ? (double)(p / W) : 0;
		yg += glass[p] ? (double)(p / W) : 0;
	}
	printf("  foam %ld, glass %ld of %zu object pixels\n", nf, ng, n_obj);
	CHECK(nf > 20 && ng > nf && (size_t)ng <= n_obj);
	CHECK(outside == 0);
	CHECK(yf / (double)nf < yg / (double)ng); /* the foam is the glass's upper part */
	memset(foam, 7, sizeof(foam));
	CHECK(truth_object_mask(&r.cam[0], scene, 0, &env, "no such object", foam, &err) == 0);
	size_t set = 0;
	for (size_t p = 0; p < W * H; p++)
		set += foam[p] != 0;
	CHECK(set == 0);
	img_free(&env);
	img_free(&alpha);
	scene_free(scene);
}

static void test_file_roundtrip_and_damage(void)
{
	struct scene *scene = load_scene("beer");
	struct rig r;
	struct transport a, b;
	struct vt_err err = { "" };
	char path[512], cmd[1200];
	const char *dir = check_tmpdir();
	double arc = 0;

	if (!scene)
		return;
	small_rig(&r, 1, 40, 30);
	struct tr_opts o = { .spp = 4, .seed = 5, .n_arc = 1, .arc_deg = &arc, .object_present = true };
	CHECK_OK(tr_compute(&r, scene, 1, 0, &o, &a, &err));
	snprintf(path, sizeof(path), "%s/transport.bin", dir);
	CHECK_OK(tr_save(&a, path, &err));
	CHECK_OK(tr_load(path, &b, &err));
	CHECK(a.n_samples == b.n_samples && a.n_samples > 0);
	CHECK(memcmp(a.sample, b.sample, a.n_samples * sizeof(struct tr_sample)) == 0);
	CHECK(memcmp(a.offset, b.offset, (40 * 30 + 1) * sizeof(uint64_t)) == 0);
	tr_free(&b);
	/* determinism: the same viewpoint traced again is bit-identical */
	CHECK_OK(tr_compute(&r, scene, 1, 0, &o, &b, &err));
	CHECK(b.n_samples == a.n_samples &&
	      memcmp(a.sample, b.sample, a.n_samples * sizeof(struct tr_sample)) == 0);
	tr_free(&b);
	/* one flipped byte in the samples */
	snprintf(cmd, sizeof(cmd),
		 "cp %s %s.bad && printf '\\377' | dd of=%s.bad bs=1 seek=%zu conv=notrunc 2>/dev/null",
		 path, path, path, (size_t)256 + (40 * 30 + 1) * 8 + 5);
	CHECK(system(cmd) == 0);
	snprintf(cmd, sizeof(cmd), "%s.bad", path);
	CHECK(tr_load(cmd, &b, &err) == -VT_ECORRUPT);
	CHECK(strstr(err.msg, "CRC") != NULL);
	/* truncated */
	snprintf(cmd, sizeof(cmd), "head -c 3000 %s > %s.short", path, path);
	CHECK(system(cmd) == 0);
	snprintf(cmd, sizeof(cmd), "%s.short", path);
	CHECK(tr_load(cmd, &b, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "truncated") != NULL);
	/* not a transport file */
	CHECK(tr_load("etc/rig-sim.json", &b, &err) == -VT_EFORMAT);
	tr_free(&a);
	scene_free(scene);
}

static void test_sensor_model(void)
{
	struct rig_camera cam = rig.cam[0];
	struct vt_image L, dn, dn2;
	const size_t n = 200 * 100;
	struct vt_err err = { "" };

	CHECK_OK(img_alloc(&L, 200, 100, 3, &err));
	for (size_t i = 0; i < n * 3; i++)
		L.data[i] = 0.5f;
	/* noise off: exactly the response of the clipped normalised irradiance */
	struct sensor_shot s = { .exposure_ms = 10, .gain = 1, .noise = false, .seed = 1 };
	CHECK_OK(sensor_expose(&cam, &L, &s, &dn, &err));
	double x = 0.5 * cam.e_per_radiance_ms * 10 / cam.full_well_e;
	double expect = nearbyint(rig_response(&cam.response, x) * 4095);
	CHECK(dn.data[0] == (float)expect && dn.data[n * 3 - 1] == (float)expect);
	img_free(&dn);
	/* noise on: electron statistics follow shot + read noise */
	s.noise = true;
	cam.response = (struct rig_response){ .kind = "linear" };
	CHECK_OK(sensor_expose(&cam, &L, &s, &dn, &err));
	double m = 0, v = 0, e_mean = 0.5 * cam.e_per_radiance_ms * 10;
	for (size_t i = 0; i < n; i++)
		m += dn.data[i * 3];
	m /= n;
	for (size_t i = 0; i < n; i++)
		v += (dn.data[i * 3] - m) * (dn.data[i * 3] - m);
	v /= n - 1;
	double to_dn = 4095 / cam.full_well_e;
	CHECK_NEAR(m, e_mean * to_dn, 0.5);
	double var_expect = (e_mean + cam.read_noise_e * cam.read_noise_e) * to_dn * to_dn + 1.0 / 12;
	CHECK_NEAR(v / var_expect, 1, 0.05);
	/* the same capture identity gives the same noise, another one different noise */
	CHECK_OK(sensor_expose(&cam, &L, &s, &dn2, &err));
	CHECK(memcmp(dn.data, dn2.data, n * 3 * sizeof(float)) == 0);
	img_free(&dn2);
	s.seed = sensor_capture_seed(1, 0, 0, "white", -1, 0, 10);
	CHECK_OK(sensor_expose(&cam, &L, &s, &dn2, &err));
	CHECK(memcmp(dn.data, dn2.data, n * 3 * sizeof(float)) != 0);
	img_free(&dn2);
	img_free(&dn);
	/* saturation and Bayer */
	for (size_t i = 0; i < n * 3; i++)
		L.data[i] = (i % 3 == 0) ? 100.0f : 0.0f;
	cam.bayer = true;
	s.noise = false;
	CHECK_OK(sensor_expose(&cam, &L, &s, &dn, &err));
	CHECK(dn.channels == 1);
	CHECK(dn.data[0] == 4095);                  /* (0,0) is R: saturated */
	CHECK(dn.data[1] == 0 && dn.data[200] == 0); /* G sites see no green */
	CHECK(dn.data[201] == 0);                   /* (1,1) is B */
	img_free(&dn);
	s.exposure_ms = -1;
	CHECK(sensor_expose(&cam, &L, &s, &dn, &err) == -VT_ERANGE);
	img_free(&L);
}

static void test_hdr_merge(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	struct vt_image L, dn[4], out, flags;
	struct hdr_exposure ex[4];
	double t[4] = { 0.5, 2, 8, 32 };
	struct vt_err err = { "" };
	size_t n = 64;

	CHECK_OK(img_alloc(&L, n, 1, 3, &err));
	for (size_t i = 0; i < n; i++)
		for (int c = 0; c < 3; c++)
			L.data[i * 3 + c] = (float)(1e-3 * pow(10, 5.0 * (double)i / (double)(n - 1)));
	L.data[(n - 1) * 3] = 1e6f; /* saturated in every exposure */
	L.data[0 * 3 + 1] = 0;     /* black */
	for (int e = 0; e < 4; e++) {
		struct sensor_shot s = { .exposure_ms = t[e], .gain = 1, .noise = false, .seed = 1 };
		CHECK_OK(sensor_expose(cam, &L, &s, &dn[e], &err));
		ex[e] = (struct hdr_exposure){ &dn[e], t[e], 1 };
	}
	CHECK_OK(hdr_merge(cam, ex, 4, NULL, &out, &flags, &err));
	for (size_t i = 0; i + 1 < n; i++) {
		double truth = L.data[i * 3 + 2], got = out.data[i * 3 + 2];
		/* inside the bracket's range: quantisation-limited relative error */
		if (truth > 0.02 && truth < 30)
			CHECK_NEAR(got / truth, 1, 0.01);
		CHECK(isfinite(got) && got >= 0);
	}
	CHECK(((int)flags.data[n - 1] & HDR_SATURATED) != 0);
	CHECK(out.data[(n - 1) * 3] > 30 && isfinite(out.data[(n - 1) * 3])); /* a lower bound */
	CHECK(((int)flags.data[0] & HDR_DARK) != 0);
	/* black: at the floor in every exposure, the censored mean under the
	 * noise model (workers/hdr.h), within a read-noise sd of the longest
	 * exposure below 0 */
	CHECK(out.data[1] <= 0 &&
	      out.data[1] > -cam->read_noise_e / (cam->e_per_radiance_ms * t[3]));
	CHECK(flags.data[n / 2] == 0);
	for (int e = 0; e < 4; e++)
		img_free(&dn[e]);
	img_free(&out);
	img_free(&flags);
	img_free(&L);
}

/*
 * A merge large enough for hdr_merge's table of the inverse response gives
 * exactly what single-pixel merges (computed without it) give: whole DN,
 * demosaiced halves and quarters, 0, the top level and beyond it, NaN.
 */
static void test_hdr_merge_table(void)
{
	const struct rig_camera *cam = &rig.cam[0];
	struct vt_image dn[4], px[4], out, flags, o1, f1;
	struct hdr_exposure ex[4], e1[4];
	double t[4] = { 0.5, 2, 8, 32 }, max = ldexp(1.0, cam->bits) - 1;
	struct vt_err err = { "" };
	size_t w = 64, h = 48, bad = 0;
	struct rng r;

	rng_seed(&r, 9);
	for (int e = 0; e < 4; e++) {
		CHECK_OK(img_alloc(&dn[e], w, h, 3, &err));
		CHECK_OK(img_alloc(&px[e], 1, 1, 3, &err));
		for (size_t i = 0; i < w * h * 3; i++) {
			double v = floor(rng_uniform(&r) * (max + 1));
			int k = (int)(i % 7);
			dn[e].data[i] = (float)(k == 0 ? v + 0.5 : k == 1 ? v + 0.25 : k == 2 ? 0 :
						k == 3 ? max : v);
		}
		dn[e].data[5] = (float)(max + 3);
		dn[e].data[7] = NAN;
		ex[e] = (struct hdr_exposure){ &dn[e], t[e], 1 };
		e1[e] = (struct hdr_exposure){ &px[e], t[e], 1 };
	}
	CHECK_OK(hdr_merge(cam, ex, 4, NULL, &out, &flags, &err));
	for (size_t p = 0; p < w * h; p++) {
		for (int e = 0; e < 4; e++)
			memcpy(px[e].data, &dn[e].data[p * 3], 3 * sizeof(float));
		if (hdr_merge(cam, e1, 4, NULL, &o1, &f1, &err)) {
			bad++;
			continue;
		}
		if (memcmp(o1.data, &out.data[p * 3], 3 * sizeof(float)) || f1.data[0] != flags.data[p])
			bad++;
		img_free(&o1);
		img_free(&f1);
	}
	CHECK(bad == 0);
	for (int e = 0; e < 4; e++) {
		img_free(&dn[e]);
		img_free(&px[e]);
	}
	img_free(&out);
	img_free(&flags);
}

static void test_envmap_lookup(void)
{
	struct vt_image env;
	double rgb[3];

	CHECK_OK(img_alloc(&env, 8, 4, 3, NULL));
	for (size_t y = 0; y < 4; y++)
		for (size_t x = 0; x < 8; x++)
			for (int c = 0; c < 3; c++)
				img_px(&env, x, y)[c] = (float)(x + 10 * y);
	/* the centre of column 5, row 1: u = (atan2 + pi) / 2pi = 5.5 / 8, v = acos(z) / pi = 1.5 / 4 */
	double phi = 5.5 / 8 * 2 * VT_PI - VT_PI, th = 1.5 / 4 * VT_PI;
	truth_envmap_lookup(&env, v3(sin(th) * cos(phi), sin(th) * sin(phi), cos(th)), rgb);
	CHECK_NEAR(rgb[0], 15, 1e-9);
	/* half-way between columns 7 and 0 wraps around */
	phi = 8.0 / 8 * 2 * VT_PI - VT_PI;
	truth_envmap_lookup(&env, v3(sin(th) * cos(phi), sin(th) * sin(phi), cos(th)), rgb);
	CHECK_NEAR(rgb[1], (17 + 10) / 2.0, 1e-9);
	img_free(&env);
}

int main(int argc, char **argv)
{
	struct vt_err err = { "" };

	check_init(argc, argv);
	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		printf("FAIL test_transport/rig: %s\n", err.msg);
		return 1;
	}
	RUN(test_synth_equals_direct);
	RUN(test_energy_bound);
	RUN(test_rim_alpha);
	RUN(test_object_mask);
	RUN(test_file_roundtrip_and_damage);
	RUN(test_sensor_model);
	RUN(test_hdr_merge);
	RUN(test_hdr_merge_table);
	RUN(test_envmap_lookup);
	return check_done();
}
