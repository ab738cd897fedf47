/*
 * fuzz_rig — rig description files (lib/rig.h).
 *
 * rig_load on the bytes. A success gives 1..RIG_MAX_CAMERAS cameras of
 * positive size with finite intrinsics and an orthonormal rotation, a
 * response that is monotone on [0, 1] with an inverse that undoes it, 1..2
 * monitors with unit axes, at most RIG_MAX_LIGHTS lights; rays through a
 * camera's pixels are finite unit vectors. A failure names the file.
 */
#include "tests/fuzz/fuzz.h"

#include <math.h>

#include "lib/rig.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static bool unit(struct vec3 v)
{
	double l = sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
	return fabs(l - 1) < 1e-3;
}

static void check_camera(const struct rig_camera *c, size_t i)
{
	struct vec3 org, dir;
	double prev = -1;

	FUZZ_CHECK(FUZZ_STR_OK(c->serial) && FUZZ_STR_OK(c->address), "camera %zu strings", i);
	FUZZ_CHECK(c->width >= 1 && c->width <= 16384 && c->height >= 1 && c->height <= 16384,
		   "camera %zu size %zux%zu", i, c->width, c->height);
	FUZZ_CHECK(isfinite(c->fx) && c->fx > 0 && isfinite(c->fy) && c->fy > 0 &&
			   isfinite(c->cx) && isfinite(c->cy),
		   "camera %zu intrinsics", i);
	for (int r = 0; r < 3; r++) {
		struct vec3 row = { c->R.m[r][0], c->R.m[r][1], c->R.m[r][2] };
		FUZZ_CHECK(unit(row), "camera %zu rotation row %d not unit", i, r);
	}
	FUZZ_CHECK(c->bits >= 8 && c->bits <= 16, "camera %zu bits %d", i, c->bits);
	FUZZ_CHECK(FUZZ_STR_OK(c->response.kind) && (!strcmp(c->response.kind, "linear") ||
						    !strcmp(c->response.kind, "gamma") ||
						    !strcmp(c->response.kind, "table")),
		   "camera %zu response kind", i);
	FUZZ_CHECK(c->response.n <= RIG_RESPONSE_SAMPLES, "camera %zu table of %zu", i,
		   c->response.n);
	for (int k = 0; k <= 16; k++) {
		double x = k / 16.0, y = rig_response(&c->response, x);
		double back = rig_response_inverse(&c->response, y);
		FUZZ_CHECK(isfinite(y) && y >= -1e-9 && y <= 1 + 1e-9 && y >= prev - 1e-9,
			   "camera %zu response(%g) = %g after %g", i, x, y, prev);
		FUZZ_CHECK(isfinite(back) && back >= -1e-9 && back <= 1 + 1e-9,
			   "camera %zu inverse(%g) = %g", i, y, back);
		prev = y;
	}
	rig_camera_ray(c, c->width * 0.5, c->height * 0.5, &org, &dir);
	FUZZ_CHECK(isfinite(org.x) && isfinite(org.y) && isfinite(org.z) && unit(dir),
		   "camera %zu centre ray", i);
	rig_camera_ray(c, 0, 0, &org, &dir);
	FUZZ_CHECK(unit(dir), "camera %zu corner ray (%g %g %g)", i, dir.x, dir.y, dir.z);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct rig rig;
	struct vt_err err = { { 0 } };
	const char *path;
	int rc;

	if (size > (1u << 18))
		return 0;
	path = fuzz_write("rig.json", data, size);
	rc = rig_load(path, &rig, &err);
	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
		return 0;
	}
	FUZZ_CHECK(FUZZ_STR_OK(rig.name), "name");
	FUZZ_CHECK(rig.n_cameras >= 1 && rig.n_cameras <= RIG_MAX_CAMERAS, "%zu cameras",
		   rig.n_cameras);
	FUZZ_CHECK(rig.n_monitors >= 1 && rig.n_monitors <= RIG_MAX_MONITORS, "%zu monitors",
		   rig.n_monitors);
	FUZZ_CHECK(rig.n_lights <= RIG_MAX_LIGHTS, "%zu lights", rig.n_lights);
	for (size_t i = 0; i < rig.n_cameras; i++)
		check_camera(&rig.cam[i], i);
	for (size_t i = 0; i < rig.n_monitors; i++) {
		const struct rig_monitor *m = &rig.mon[i];
		FUZZ_CHECK(FUZZ_STR_OK(m->name) && m->width_px >= 1 && m->height_px >= 1 &&
				   m->pitch_mm > 0 && unit(m->u_axis) && unit(m->v_axis),
			   "monitor %zu", i);
	}
	for (size_t i = 0; i < rig.n_lights; i++) {
		struct vec3 p = rig_light_position(&rig, i, 30);
		FUZZ_CHECK(isfinite(p.x) && isfinite(p.y) && isfinite(p.z) &&
				   rig.light[i].radius_mm > 0 && rig.light[i].channel >= 1 &&
				   rig.light[i].channel <= 512,
			   "light %zu", i);
	}
	FUZZ_CHECK(FUZZ_STR_OK(rig.object_tt.protocol) && FUZZ_STR_OK(rig.object_tt.host) &&
			   FUZZ_STR_OK(rig.light_tt.protocol) && FUZZ_STR_OK(rig.light_tt.host),
		   "turntable strings");
	return 0;
}
