/*
 * Light accounting (issue 14): render/coverage.h's parts of the map for the
 * standard rig, and tests/sim truth_render_parts() against truth_render().
 */
#include "tests/unit/check.h"

#include "render/coverage.h"
#include "tests/sim/scene.h"
#include "tests/sim/truth.h"

#define DEG (VT_PI / 180)

static struct rig rig;

/* Unit direction at elevation el, azimuth az (degrees, lab frame). */
static struct vec3 dir_deg(double el, double az)
{
	return v3(cos(el * DEG) * cos(az * DEG), cos(el * DEG) * sin(az * DEG), sin(el * DEG));
}

/* The 4 lights at the paper's 11 rotations of 24 degrees. */
static int plan_parts(double tt, struct cov *c)
{
	int light[44];
	double rot[44];
	for (int r = 0; r < 11; r++)
		for (int l = 0; l < 4; l++) {
			light[4 * r + l] = l;
			rot[4 * r + l] = 24.0 * r;
		}
	return cov_init(&rig, tt, NULL, light, rot, 44, c, NULL);
}

static void test_classify(void)
{
	struct cov c;
	CHECK_OK(plan_parts(0, &c));
	/* the back monitor is behind the object (+y), the bottom one under it */
	CHECK(cov_classify(&c, dir_deg(0, 90)) == COV_BACK);
	CHECK(cov_classify(&c, dir_deg(-89, 0)) == COV_BOTTOM);
	/* light 1 (35 deg up) at rotation 0 and 120 (azimuth 150, 270 deg), and between two rotations */
	CHECK(cov_classify(&c, dir_deg(35, 150)) == COV_LIGHTS);
	CHECK(cov_classify(&c, dir_deg(35, 270)) == COV_LIGHTS);
	CHECK(cov_classify(&c, dir_deg(45, 282)) == COV_LIGHTS);
	/* above the back monitor, where the arc never turns, and the horizon band under the arc */
	CHECK(cov_classify(&c, dir_deg(60, 90)) == COV_NONE);
	CHECK(cov_classify(&c, dir_deg(-12, 270)) == COV_NONE);
	/* the arc is fixed in the lab: at another turntable angle only the bottom monitor turns */
	struct cov c2;
	CHECK_OK(plan_parts(90, &c2));
	CHECK(cov_classify(&c2, dir_deg(0, 90)) == COV_BACK);
	CHECK(cov_classify(&c2, dir_deg(35, 270)) == COV_LIGHTS);
	/* the bottom monitor (480 x 270 mm) turned by 90 deg: its long side along y */
	CHECK(cov_classify(&c, v3_norm(v3(200, 0, -70))) == COV_BOTTOM);
	CHECK(cov_classify(&c2, v3_norm(v3(200, 0, -70))) != COV_BOTTOM);
	CHECK(cov_classify(&c2, v3_norm(v3(0, 200, -70))) == COV_BOTTOM);
	size_t w = 64, h = 32, n[COV_N_PARTS] = { 0 };
	uint8_t lab[64 * 32];
	cov_label_map(&c, w, h, lab);
	for (size_t i = 0; i < w * h; i++)
		n[lab[i] < COV_N_PARTS ? lab[i] : 0]++;
	for (int p = 0; p < COV_N_PARTS; p++)
		CHECK(n[p] > 0);
	printf("  64x32 map: back %zu, bottom %zu, lights %zu, none %zu texels; cap %.1f deg\n", n[0],
	       n[1], n[2], n[3], c.cap_rad / DEG);
	cov_free(&c);
	cov_free(&c2);
}

static void test_truth_parts(void)
{
	struct scene *s = NULL;
	struct vt_err err = { "" };
	CHECK_OK(scene_load("tests/sim/scenes/glass-sphere.json", &s, &err));
	if (!s)
		return;
	/* a map bright enough everywhere that every part gets light */
	struct vt_image env = { 0 }, full = { 0 }, parts = { 0 };
	size_t w = 64, h = 32;
	CHECK_OK(img_alloc(&env, w, h, 3, NULL));
	for (size_t y = 0; y < h; y++)
		for (size_t x = 0; x < w; x++)
			for (int c = 0; c < 3; c++)
				img_px(&env, x, y)[c] = (float)(0.2 + 0.8 * (double)((x * 7 + y * 3 + 2 * c) % 11) / 10);
	uint8_t lab[64 * 32];
	struct cov cv;
	CHECK_OK(plan_parts(0, &cv));
	cov_label_map(&cv, w, h, lab);
	struct rig_camera cam = rig.cam[0];
	rig_camera_resize(&cam, 32, 24, NULL);
	struct truth_render_opts o = { .spp = 4, .seed = 3, .threads = 0 };
	CHECK_OK(truth_render(&cam, s, 0, &env, &o, &full, NULL, &err));
	CHECK_OK(truth_render_parts(&cam, s, 0, &env, lab, COV_N_PARTS, &o, &parts, NULL, &err));
	CHECK(truth_render_parts(&cam, s, 0, &env, lab, 2, &o, &parts, NULL, &err) == -VT_ERANGE);
	if (full.data && parts.data) {
		double max_rel = 0;
		for (size_t i = 0; i < 32 * 24; i++)
			for (int c = 0; c < 3; c++) {
				double sum = 0, r = full.data[3 * i + (size_t)c];
				for (int p = 0; p < COV_N_PARTS; p++)
					sum += parts.data[i * 3 * COV_N_PARTS + 3 * (size_t)p + (size_t)c];
				max_rel = fmax(max_rel, fabs(sum - r) / fmax(1e-6, r));
			}
		CHECK(max_rel < 1e-5);
		/* camera 0 looks level at the back monitor: through the middle of the ball it is
		 * (nearly) all the back monitor's light; the sphere's front reflection adds a little */
		const float *px = img_px(&parts, 16, 12);
		double tot = 0;
		for (int p = 0; p < COV_N_PARTS; p++)
			tot += px[3 * p + 1];
		CHECK(tot > 0 && px[3 * COV_BACK + 1] > 0.8 * tot);
		printf("  parts sum to truth_render within %.2g (relative); centre pixel %.0f %% back\n",
		       max_rel, tot > 0 ? 100 * px[3 * COV_BACK + 1] / tot : 0);
	}
	cov_free(&cv);
	img_free(&env);
	img_free(&full);
	img_free(&parts);
	scene_free(s);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	struct vt_err err = { "" };
	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		printf("FAIL test_coverage/setup: %s\n", err.msg);
		return 1;
	}
	RUN(test_classify);
	RUN(test_truth_parts);
	return check_done();
}
