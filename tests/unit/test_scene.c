/* Unit tests of tests/sim/scene, ply and geom: the six scenes, the format's errors, PLY I/O. */
#include "tests/unit/check.h"

#include <errno.h>
#include <stdint.h>

#include "tests/sim/geom.h"
#include "tests/sim/ply.h"
#include "tests/sim/scene.h"

static const char *const scenes[] = { "glass-sphere", "mirror-ball", "wine-glass",
				      "beer", "mug", "frosted" };

static void write_file(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	if (!f) {
		perror(path);
		exit(2);
	}
	fputs(text, f);
	fclose(f);
}

static void test_standard_scenes_load(void)
{
	for (size_t i = 0; i < sizeof(scenes) / sizeof(scenes[0]); i++) {
		char path[256];
		struct scene *s = NULL;
		struct vt_err err = { "" };
		struct vec3 lo, hi;
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", scenes[i]);
		int rc = scene_load(path, &s, &err);
		if (rc)
			printf("  %s: %s\n", path, err.msg);
		CHECK(rc == 0);
		if (rc)
			continue;
		CHECK(strcmp(scene_name(s), scenes[i]) == 0);
		scene_bounds(s, &lo, &hi);
		/* stands on z = 0 (the sphere floats), fits the rig: radius <= 60, 50..160 mm tall */
		CHECK(lo.z >= -1e-9 && lo.z <= 5 + 1e-9);
		CHECK(hi.z - lo.z >= 50 && hi.z <= 160);
		CHECK(fmax(fmax(-lo.x, hi.x), fmax(-lo.y, hi.y)) <= 60);
		scene_free(s);
	}
}

static void test_scene_contents(void)
{
	struct scene *s = NULL;
	struct vt_err err = { "" };

	CHECK_OK(scene_load("tests/sim/scenes/beer.json", &s, &err));
	if (!s)
		return;
	CHECK(s->n_objects == 3);
	CHECK(s->obj[0].mat.kind == SCENE_DIELECTRIC && s->obj[0].mat.ior == 1.5);
	CHECK(s->obj[1].mat.kind == SCENE_DIELECTRIC && s->obj[1].mat.ior == 1.33);
	CHECK(s->obj[0].priority > s->obj[1].priority);
	CHECK(s->obj[1].mat.absorption[2] > s->obj[1].mat.absorption[0]); /* amber */
	CHECK(s->obj[2].mat.kind == SCENE_DIFFUSE);
	CHECK(s->obj[0].shape.kind == GEOM_REVOLVE);
	scene_free(s);
	s = NULL;
	CHECK_OK(scene_load("tests/sim/scenes/mug.json", &s, &err));
	if (!s)
		return;
	CHECK(s->obj[1].shape.kind == GEOM_MESH && s->obj[1].shape.n_tri > 500);
	CHECK(s->obj[1].mat.coat_ior == 1.5 && s->obj[1].mat.coat_roughness > 0);
	scene_free(s);
	s = NULL;
	CHECK_OK(scene_load("tests/sim/scenes/frosted.json", &s, &err));
	if (s)
		CHECK(s->obj[0].mat.roughness >= 0.2 && s->obj[0].mat.roughness <= 0.3);
	scene_free(s);
}

/* Each malformed scene must fail with the file and the field named in the message. */
static void test_scene_errors(void)
{
	static const struct {
		const char *json;
		const char *expect; /* substring of the message */
	} cases[] = {
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0,45], \"radius\": \"big\"}, \"material\": {\"type\": \"mirror\", "
		  "\"reflectance\": [1,1,1]}}]}",
		  "objects[0].shape.radius: expected a number" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0,45], \"radius\": 4}, \"material\": {\"type\": \"dielectric\", "
		  "\"ior\": 0.5}}]}",
		  "objects[0].material.ior: 0.5 is outside" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0,45], \"radius\": 4}, \"material\": {\"type\": \"dielectric\", "
		  "\"ior\": 1.5, \"rougness\": 0.2}}]}",
		  "objects[0].material.rougness: unknown field" },
		{ "{\"name\": \"x\", \"colour\": 1, \"objects\": []}", "scene.colour: unknown field" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"m\", \"shape\": {\"type\": \"mesh\", "
		  "\"ply\": \"nowhere.ply\"}, \"material\": {\"type\": \"diffuse\", \"albedo\": [1,1,1]}}]}",
		  "objects[0].shape.ply: ply " },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"m\", \"shape\": {\"type\": \"mesh\", "
		  "\"ply\": \"cut.ply\"}, \"material\": {\"type\": \"diffuse\", \"albedo\": [1,1,1]}}]}",
		  "truncated" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"r\", \"shape\": {\"type\": \"revolve\", "
		  "\"profile\": [[1,0],[5,0],[5,5],[0,5]]}, \"material\": {\"type\": \"mirror\", "
		  "\"reflectance\": [1,1,1]}}]}",
		  "objects[0].shape.profile: the profile must start and end on the axis" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"r\", \"shape\": {\"type\": \"cube\"}, "
		  "\"material\": {\"type\": \"mirror\", \"reflectance\": [1,1,1]}}]}",
		  "objects[0].shape.type: 'cube' is not a shape" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0], \"radius\": 4}, \"material\": {\"type\": \"mirror\", "
		  "\"reflectance\": [1,1,1]}}]}",
		  "objects[0].shape.center" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0,1], \"radius\": 4}, \"material\": {\"type\": \"diffuse\", "
		  "\"albedo\": [0.5,0.5,1.5]}}]}",
		  "objects[0].material.albedo" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0,1], \"radius\": 4}}]}",
		  "objects[0].material: missing" },
		{ "{\"name\": \"x\", \"objects\": [{\"name\": \"s\", \"shape\": {\"type\": \"sphere\", "
		  "\"center\": [0,0,1], \"radius\": 4}, \"material\": {\"type\": \"dielectric\", "
		  "\"ior\": 1.5}},", "bad.json:" },
	};
	const char *dir = check_tmpdir();
	char path[512], ply[512];

	snprintf(ply, sizeof(ply), "%s/cut.ply", dir);
	write_file(ply, "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
			"property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
			"end_header\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3");
	snprintf(path, sizeof(path), "%s/bad.json", dir);
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		struct scene *s = NULL;
		struct vt_err err = { "" };
		write_file(path, cases[i].json);
		int rc = scene_load(path, &s, &err);
		CHECK(rc < 0 && s == NULL);
		bool named = strstr(err.msg, cases[i].expect) != NULL && strstr(err.msg, "bad.json") != NULL;
		if (!named)
			printf("  case %zu: message '%s' lacks '%s'\n", i, err.msg, cases[i].expect);
		CHECK(named);
	}
}

static void test_ply_roundtrip(void)
{
	const char *dir = check_tmpdir();
	double v[] = { 0, 0, 0, 2, 0, 0, 2, 3, 0, 0, 3, 0.5 };
	uint32_t t[] = { 0, 1, 2, 0, 2, 3 };
	struct ply_mesh m = { 4, 2, v, t }, r;
	struct vt_err err = { "" };
	char path[512];

	for (int bin = 0; bin < 2; bin++) {
		snprintf(path, sizeof(path), "%s/q%d.ply", dir, bin);
		CHECK_OK(ply_save(path, &m, bin, &err));
		CHECK_OK(ply_load(path, &r, &err));
		CHECK(r.n_vert == 4 && r.n_tri == 2);
		if (r.n_vert == 4 && r.n_tri == 2) {
			for (int i = 0; i < 12; i++)
				CHECK(r.v[i] == v[i]);
			for (int i = 0; i < 6; i++)
				CHECK(r.tri[i] == t[i]);
		}
		ply_free(&r);
	}
	/* quads are fan-triangulated; extra properties and elements skipped */
	snprintf(path, sizeof(path), "%s/quad.ply", dir);
	write_file(path, "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty double x\n"
			 "property double y\nproperty double z\nproperty uchar red\nelement face 1\n"
			 "property list uchar int vertex_indices\nproperty float q\nelement edge 1\n"
			 "property int a\nproperty int b\nend_header\n0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n"
			 "4 0 1 2 3 0.5\n0 1\n");
	CHECK_OK(ply_load(path, &r, &err));
	CHECK(r.n_tri == 2 && r.tri[3] == 0 && r.tri[4] == 2 && r.tri[5] == 3);
	ply_free(&r);
	/* binary: a truncated file and an out-of-range index are errors naming the file */
	snprintf(path, sizeof(path), "%s/q1.ply", dir);
	FILE *f = fopen(path, "r+");
	CHECK(f != NULL);
	if (f) {
		CHECK(ftruncate(fileno(f), 200) == 0);
		fclose(f);
	}
	CHECK(ply_load(path, &r, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "q1.ply") && strstr(err.msg, "truncated"));
	snprintf(path, sizeof(path), "%s/idx.ply", dir);
	write_file(path, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
			 "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
			 "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n");
	CHECK(ply_load(path, &r, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "out of range") != NULL);
	write_file(path, "ply\nformat binary_big_endian 1.0\nend_header\n");
	CHECK(ply_load(path, &r, &err) == -VT_EFORMAT);
	CHECK(strstr(err.msg, "binary_big_endian") != NULL);
	write_file(path, "ply\nformat ascii 1.0\nelement vertex 99999999999\nend_header\n");
	CHECK(ply_load(path, &r, &err) == -VT_EFORMAT);
	CHECK(ply_load("/nonexistent/x.ply", &r, &err) == -VT_EMISSING);
}

/* Geometry against closed forms: a revolved cylinder, a cone, a mesh box. */
static void test_geom_shapes(void)
{
	struct geom_shape g;
	struct geom_hit h;
	struct vt_err err = { "" };
	/* a closed cylinder r = 10, z in [0, 20], listed clockwise (orientation is found) */
	double r[] = { 0, 10, 10, 0 }, z[] = { 20, 20, 0, 0 };

	CHECK_OK(geom_revolve(&g, r, z, 4, 30, "cyl", &err));
	/* from outside along -x at height 5: hits r = 10, normal +x */
	CHECK(geom_intersect(&g, v3(50, 0, 5), v3(-1, 0, 0), 0, INFINITY, false, &h));
	CHECK_NEAR(h.t, 40, 1e-12);
	CHECK_NEAR(h.ng.x, 1, 1e-12);
	CHECK_NEAR(h.ns.x, 1, 1e-12); /* 90 degree rim: not smoothed */
	/* an oblique ray into the top disc: z = 20 at x = 3 */
	struct vec3 d = v3_norm(v3(-1, 0, -1));
	CHECK(geom_intersect(&g, v3(23, 0, 40), d, 0, INFINITY, false, &h));
	CHECK_NEAR(h.t, 20 * sqrt(2.0), 1e-12);
	CHECK_NEAR(h.ng.z, 1, 1e-12);
	/* from inside: exits through the wall at the far side, off-axis chord */
	CHECK(geom_intersect(&g, v3(0, 6, 10), v3(1, 0, 0), 0, INFINITY, false, &h));
	CHECK_NEAR(h.t, 8, 1e-12);
	CHECK_NEAR(h.ng.x, 0.8, 1e-12);
	CHECK_NEAR(h.ng.y, 0.6, 1e-12);
	CHECK(!geom_intersect(&g, v3(50, 0, 25), v3(-1, 0, 0), 0, INFINITY, false, &h));
	geom_free(&g);

	/* a cone: apex (0, 10), base r = 10 at z = 0; a vertical ray at x = 4 meets z = 6 */
	double rc[] = { 0, 10, 0 }, zc[] = { 0, 0, 10 };
	CHECK_OK(geom_revolve(&g, rc, zc, 3, 30, "cone", &err));
	CHECK(geom_intersect(&g, v3(4, 0, 30), v3(0, 0, -1), 0, INFINITY, false, &h));
	CHECK_NEAR(h.t, 24, 1e-12);
	CHECK_NEAR(h.ng.x, sqrt(0.5), 1e-12);
	CHECK_NEAR(h.ng.z, sqrt(0.5), 1e-12);
	geom_free(&g);

	/* the unit cube as a mesh */
	double v[] = { 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1 };
	uint32_t t[] = { 0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
			 1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6, 3, 0, 4, 3, 4, 7 };
	CHECK_OK(geom_mesh(&g, v, 8, t, 12, "cube", &err));
	CHECK(geom_intersect(&g, v3(0.3, 0.4, 5), v3(0, 0, -1), 0, INFINITY, false, &h));
	CHECK_NEAR(h.t, 4, 1e-12);
	CHECK_NEAR(h.ng.z, 1, 1e-12); /* outward */
	CHECK(geom_intersect(&g, v3(0.3, 0.4, 0.5), v3(1, 0, 0), 0, INFINITY, false, &h));
	CHECK_NEAR(h.t, 0.7, 1e-12);
	CHECK_NEAR(h.ng.x, 1, 1e-12);
	CHECK(!geom_intersect(&g, v3(1.5, 0.4, 5), v3(0, 0, -1), 0, INFINITY, false, &h));
	geom_free(&g);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_standard_scenes_load);
	RUN(test_scene_contents);
	RUN(test_scene_errors);
	RUN(test_ply_roundtrip);
	RUN(test_geom_shapes);
	return check_done();
}
