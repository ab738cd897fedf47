/* lib/rig: the standard rig loads, the camera model round-trips, bad fields are named. */
#include "tests/unit/check.h"

#include "lib/rig.h"

static void test_standard_rig(void)
{
	struct rig rig;
	struct vt_err err = { "" };

	CHECK_OK(rig_load("etc/rig-sim.json", &rig, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	CHECK(rig.n_cameras == 6);
	CHECK(rig.n_monitors == 2);
	CHECK(rig.n_lights == 4);
	/* cameras ~10 degrees apart in elevation, in one vertical plane (x = 0) */
	for (size_t i = 0; i + 1 < rig.n_cameras; i++) {
		struct vec3 a = rig.cam[i].center, b = rig.cam[i + 1].center, t = v3(0, 0, 70);
		double ea = atan2(a.z - t.z, -a.y), eb = atan2(b.z - t.z, -b.y);
		CHECK_NEAR((eb - ea) * 180 / VT_PI, 10, 0.5);
		CHECK_NEAR(a.x, 0, 1e-9);
	}
	/* the back monitor is 16:9 and faces the cameras */
	struct rig_monitor *m = &rig.mon[RIG_BACK];
	CHECK_NEAR((double)m->width_px / (double)m->height_px, 16.0 / 9.0, 0.01);
	struct vec3 n = v3_cross(m->v_axis, m->u_axis);
	CHECK(v3_dot(n, v3_sub(rig.cam[0].center, m->origin)) > 0);
	/* the bottom monitor faces up and turns with the object */
	struct vec3 o, u, v;
	rig_monitor_frame(&rig.mon[RIG_BOTTOM], 90, &o, &u, &v);
	CHECK_NEAR(v3_cross(v, u).z, 1, 1e-12);
	CHECK_NEAR(u.y, 1, 1e-12);
	/* the noise model the fits assume is, until calibration, the simulator's truth */
	for (size_t i = 0; i < rig.n_cameras; i++) {
		const struct rig_camera *c = &rig.cam[i];
		double maxdn = (double)((1u << c->bits) - 1);
		CHECK_NEAR(c->noise.K_dn_per_e, maxdn / c->full_well_e, 1e-12);
		CHECK_NEAR(c->noise.read_noise_e, c->read_noise_e, 1e-12);
		CHECK_NEAR(c->noise.saturation_dn, maxdn, 0);
		CHECK_NEAR(c->noise.dark_dn, 0, 0);
		CHECK_NEAR(rig_noise_full_scale_e(c, 1), c->full_well_e, 1e-9);
		CHECK_NEAR(rig_noise_full_scale_e(c, 2), c->full_well_e / 2, 1e-9);
		CHECK(!strcmp(c->noise.source, "simulator-truth"));
	}
}

static void test_camera_roundtrip(void)
{
	struct rig rig;
	CHECK_OK(rig_load("etc/rig-sim.json", &rig, NULL));
	for (size_t c = 0; c < rig.n_cameras; c++) {
		struct rig_camera *cam = &rig.cam[c];
		for (double px = 0.5; px < 640; px += 91.3)
			for (double py = 0.5; py < 480; py += 67.1) {
				struct vec3 o, d;
				double qx, qy;
				rig_camera_ray(cam, px, py, &o, &d);
				CHECK_NEAR(v3_len(d), 1, 1e-12);
				CHECK(rig_camera_project(cam, v3_madd(o, d, 812.5), &qx, &qy));
				CHECK_NEAR(qx, px, 1e-6);
				CHECK_NEAR(qy, py, 1e-6);
			}
		/* the principal point looks at the turntable target */
		double px, py;
		CHECK(rig_camera_project(cam, v3(0, 0, 70), &px, &py));
		CHECK_NEAR(px, 320, 1e-6);
		CHECK_NEAR(py, 240, 1e-6);
	}
	struct rig_camera small = rig.cam[0];
	CHECK_OK(rig_camera_resize(&small, 160, 120, NULL));
	CHECK_NEAR(small.fx, 275, 1e-9);
	CHECK(rig_camera_resize(&small, 160, 160, NULL) == -VT_ERANGE);
}

static void test_response(void)
{
	struct rig rig;
	CHECK_OK(rig_load("etc/rig-sim.json", &rig, NULL));
	const struct rig_response *r = &rig.cam[0].response;
	double prev = -1;
	for (int i = 0; i <= 1000; i++) {
		double x = i / 1000.0, y = rig_response(r, x);
		CHECK(y > prev);
		prev = y;
		CHECK_NEAR(rig_response_inverse(r, y), x, 1e-9);
	}
	CHECK(rig_response(r, 0.25) > 0.4); /* genuinely non-linear */
	struct rig_response t = { .kind = "table", .n = 3, .table = { 0, 0.7, 1 } };
	CHECK_NEAR(rig_response(&t, 0.25), 0.35, 1e-12);
	CHECK_NEAR(rig_response_inverse(&t, 0.35), 0.25, 1e-12);
	/* prepared once (the HDR merge, the sensor): exactly the same values */
	struct rig_response lin = { .kind = "linear" };
	const struct rig_response *all[3] = { r, &t, &lin };
	for (int k = 0; k < 3; k++) {
		struct rig_curve c;
		rig_curve_prepare(all[k], &c);
		int same = 0;
		for (int i = -10; i <= 4105; i++) {
			double y = i / 4095.0;
			same += rig_curve_inverse(&c, y) == rig_response_inverse(all[k], y);
			same += rig_curve_response(&c, y) == rig_response(all[k], y);
		}
		CHECK(same == 2 * 4116);
	}
}

static void write_file(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	fputs(text, f);
	fclose(f);
}

/* Rewrite one field of the standard rig and check the error names it. */
static void bad_rig(const char *from, const char *to, const char *expect)
{
	static char dir[256];
	char path[300], cmd[1024];
	struct rig rig;
	struct vt_err err = { "" };

	if (!dir[0])
		snprintf(dir, sizeof(dir), "%s", check_tmpdir());
	snprintf(path, sizeof(path), "%s/rig.json", dir);
	snprintf(cmd, sizeof(cmd), "sed '0,/%s/s//%s/' etc/rig-sim.json > %s", from, to, path);
	CHECK(system(cmd) == 0);
	int rc = rig_load(path, &rig, &err);
	CHECK(rc < 0);
	if (!strstr(err.msg, expect)) {
		printf("  expected \"%s\" in: %s\n", expect, err.msg);
		check_failed_ = 1;
	}
}

static void test_bad_rigs(void)
{
	bad_rig("\"fx\": 1100.0", "\"fx\": -3", "cameras[0].fx: -3 is outside");
	bad_rig("\"fx\": 1100.0", "\"fx\": \"big\"", "cameras[0].fx: expected a number");
	bad_rig("\"serial\": \"VT-GV01\"", "\"serial\": \"VT-GV00\"", "cameras[1].serial: \"VT-GV00\" repeats");
	bad_rig("\"bits\": 12", "\"bits\": 10", "cameras[0].bits: 10 is not 8, 12 or 16");
	bad_rig("\"gamma\": 2.2", "\"gamma\": 2.2, \"gama\": 1", "cameras[0].response.gama: unknown field");
	bad_rig("\"protocol\": \"modbus-tcp\"", "\"protocol\": \"can\"", "turntables.object.protocol");
	bad_rig("\"u_axis\": \\[", "\"u_axis\": [0.5, ", "monitors[0].u_axis");
	bad_rig("\"vid\": \"16c0\"", "\"vid\": \"xyz\"", "light_array.vid");
	bad_rig("\"K_dn_per_e\": 0.20475", "\"K_dn_per_e\": 0", "cameras[0].noise.K_dn_per_e: 0 is outside");
	bad_rig("\"dark_dn\": 0", "\"dark_dn\": 4094.5", "cameras[0].noise: saturation_dn 4095 must exceed dark_dn 4094.5");
	bad_rig("\"source\": \"simulator-truth\"", "\"src\": 1", "cameras[0].noise.src: unknown field");
	char dir[256], path[300];
	snprintf(dir, sizeof(dir), "%s", check_tmpdir());
	snprintf(path, sizeof(path), "%s/t.json", dir);
	write_file(path, "{\"format\": \"vitrine-rig\", \"version\": 1,\n \"cameras\": [}\n");
	struct vt_err err = { "" };
	struct rig rig;
	CHECK(rig_load(path, &rig, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, ":2:") != NULL);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_standard_rig);
	RUN(test_camera_roundtrip);
	RUN(test_response);
	RUN(test_bad_rigs);
	return check_done();
}
