/* Unit tests of daemon/plan: the shipped plans, the step enumeration, bad fields. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "lib/json_util.h"
#include "lib/plan.h"
#include "lib/rig.h"
#include "tests/unit/check.h"

static void test_paper_counts(void)
{
	struct plan p;
	struct vt_err err = {{0}};
	int rc = plan_load("etc/plans/paper.json", &p, &err);

	CHECK(rc == 0);
	if (rc) {
		printf("  %s\n", err.msg);
		return;
	}
	/* DESIGN §1: 3 backdrops + 300 sweeps + 11 x 4 lights per position, and the
	 * same 300 sweeps on the bottom monitor for cameras 4 and 5 (plan.h "monitors") */
	CHECK(p.steps_per_position == 3 + 300 + 300 + 44);
	CHECK(p.positions == 72);
	CHECK(plan_total_images(&p) == 72u * (3 * 6 + 300 * 3 + 300 * 2 + 44 * 6));
	/* the paper's 337,824 counts the 3 object-free references per alpha viewpoint;
	 * the bottom sweeps add 300 x 2 cameras x 4 exposures per position */
	CHECK(plan_total_exposures(&p) + 72u * 3 * 6 == 337824 + 72u * 300 * 2 * 4);
}

static void test_demo_enumeration(void)
{
	struct plan p;
	struct plan_step s, prev;
	struct vt_err err = {{0}};
	size_t alpha = 0, env = 0, refl = 0;
	int rc = plan_load("etc/plans/demo.json", &p, &err);

	CHECK(rc == 0);
	if (rc) {
		printf("  %s\n", err.msg);
		return;
	}
	for (uint64_t id = 0; id < plan_total_steps(&p); id++) {
		CHECK_OK(plan_step(&p, id, 960, 540, 640, 640, &s));
		CHECK(s.id == id);
		if (s.pos == 0) {
			alpha += s.stage == PLAN_ALPHA;
			env += s.stage == PLAN_ENVMATTE;
			refl += s.stage == PLAN_REFLECTANCE;
		}
		/* stage order within a position never goes back (DESIGN §1) */
		if (id && prev.pos == s.pos)
			CHECK(s.stage >= prev.stage);
		/* the arc moves monotonically within a position and never rewinds between */
		if (id && s.stage == PLAN_REFLECTANCE && prev.stage == PLAN_REFLECTANCE &&
		    prev.pos == s.pos)
			CHECK(s.pos % 2 ? s.arc_deg <= prev.arc_deg : s.arc_deg >= prev.arc_deg);
		CHECK(strlen(s.image.file) > 4 &&
		      !strcmp(s.image.file + strlen(s.image.file) - 4, ".exr"));
		prev = s;
	}
	/* black, 30 sweeps per swept monitor (the bottom one if "monitors" names it) */
	size_t n_mon = 1 + (p.n_env_cameras[RIG_BOTTOM] > 0);
	CHECK(alpha == 6 && env == 1 + (10 + 8 + 12) * n_mon && refl == 44);
	/* the paper's angular coverage (issue 14): >= 12 positions all round, 11 arc
	 * rotations of 24 degrees, both monitors swept for every camera (lib/plan.h) */
	CHECK(p.positions >= 12 && fabs(p.step_deg * (double)p.positions - 360) < 1e-9);
	CHECK(p.rotations == 11 && fabs(p.rotation_step_deg - 24) < 1e-12 && p.n_lights == 4);
	for (int m = RIG_BACK; m <= RIG_BOTTOM; m++) {
		CHECK(p.n_env_cameras[m] == 6);
		for (size_t c = 0; c < p.n_env_cameras[m] && c < 6; c++)
			CHECK(p.env_camera[m][c] == (int)c);
	}
	CHECK(plan_step(&p, plan_total_steps(&p), 960, 540, 640, 640, &s) == -VT_ERANGE);

	/* last reflectance step of position 0 and first of position 1 share a rotation */
	{
		uint64_t last0 = p.steps_per_position - 1, first1 = p.steps_per_position + 6 + env;
		struct plan_step a, b;
		CHECK_OK(plan_step(&p, last0, 960, 540, 640, 640, &a));
		CHECK_OK(plan_step(&p, first1, 960, 540, 640, 640, &b));
		CHECK(a.stage == PLAN_REFLECTANCE && b.stage == PLAN_REFLECTANCE);
		CHECK(a.rotation == 10 && b.rotation == 10);
	}
	/* names and patterns */
	CHECK_OK(plan_step(&p, 0, 960, 540, 640, 640, &s));
	CHECK(!strcmp(s.image.file, "backdrop-0.exr") && s.back.kind == PAT_SINUSOID &&
	      s.bottom.kind == PAT_SINUSOID && !strcmp(s.image.reference, "backdrop-0-ref.exr"));
	CHECK_OK(plan_step(&p, 6, 960, 540, 640, 640, &s));
	CHECK(!strcmp(s.stem, "black") && s.back.kind == PAT_BLACK && s.hdr);
	CHECK_OK(plan_step(&p, 7, 960, 540, 640, 640, &s));
	CHECK(!strcmp(s.stem, "sweep-h-000") && s.back.kind == PAT_SWEEP);
	CHECK_NEAR(s.back.offset_px, 960.0 / 20, 1e-9);
	CHECK(plan_step_has_camera(&p, &s, 4) && plan_step_has_camera(&p, &s, 1));
}

/*
 * Reflectance between the sweeps (plan.h): the paper plan's steps of a
 * position are those of the plain order, each once; the arc changes rotation
 * only across sweep steps (it turns while the monitors sweep), in the plain
 * order's direction; every chunk between two rotations has the same length
 * within one step.
 */
static void test_between_sweeps(void)
{
	json_t *doc;
	struct plan on, off;
	struct vt_err err = {{0}};
	int rc = vtj_load("etc/plans/paper.json", &doc, &err);

	CHECK(rc == 0);
	if (rc)
		return;
	json_object_set_new(json_object_get(doc, "reflectance"), "between_sweeps", json_true());
	CHECK_OK(plan_parse(doc, "paper (on)", &on, &err));
	json_object_set_new(json_object_get(doc, "reflectance"), "between_sweeps", json_false());
	CHECK_OK(plan_parse(doc, "paper (off)", &off, &err));
	json_decref(doc);
	CHECK(on.between_sweeps && !off.between_sweeps);
	CHECK(on.steps_per_position == off.steps_per_position);
	for (size_t pos = 0; pos < 2; pos++) {
		size_t n = on.steps_per_position, chunk = 0, chunk_min = n, chunk_max = 0;
		size_t turns = 0;
		static char seen[700];
		struct plan_step a, b, prev;
		bool light_seen = false;
		double last_arc = 0;
		memset(&prev, 0, sizeof(prev));
		memset(seen, 0, sizeof(seen));
		CHECK(n < sizeof(seen));
		for (size_t k = 0; k < n; k++) {
			uint64_t id = pos * n + k;
			CHECK_OK(plan_step(&on, id, 960, 540, 640, 640, &a));
			CHECK(a.id == id && a.pos == pos && a.k == k);
			/* the same step is somewhere in the plain order: find it by name */
			bool found = false;
			for (size_t j = 0; j < n && !found; j++) {
				CHECK_OK(plan_step(&off, pos * n + j, 960, 540, 640, 640, &b));
				if (!strcmp(a.stem, b.stem)) {
					found = true;
					CHECK(!seen[j]);
					seen[j] = 1;
					CHECK(a.stage == b.stage && a.light == b.light &&
					      a.arc_deg == b.arc_deg && a.back.kind == b.back.kind &&
					      a.back.offset_px == b.back.offset_px &&
					      a.bottom.offset_px == b.bottom.offset_px &&
					      a.n_cameras == b.n_cameras);
				}
			}
			CHECK(found);
			if (k < 3)
				CHECK(a.stage == PLAN_ALPHA);
			if (a.stage == PLAN_ENVMATTE)
				chunk++;
			if (a.stage == PLAN_REFLECTANCE) {
				if (light_seen && prev.stage == PLAN_REFLECTANCE)
					CHECK(a.arc_deg == prev.arc_deg); /* lamps of one rotation */
				if (light_seen && prev.stage != PLAN_REFLECTANCE) {
					/* a new rotation, after sweeps only, the arc never going back */
					CHECK(prev.stage == PLAN_ENVMATTE && prev.light < 0);
					CHECK(pos % 2 ? a.arc_deg < last_arc : a.arc_deg > last_arc);
					chunk_min = chunk < chunk_min ? chunk : chunk_min;
					chunk_max = chunk > chunk_max ? chunk : chunk_max;
					turns++;
				}
				if (!light_seen)
					CHECK(a.rotation == (pos % 2 ? 10u : 0u));
				chunk = 0;
				light_seen = true;
				last_arc = a.arc_deg;
			}
			prev = a;
		}
		CHECK(prev.stage == PLAN_REFLECTANCE && prev.rotation == (pos % 2 ? 0u : 10u));
		CHECK(turns == 10 && chunk_max <= chunk_min + 1 && chunk_min >= 60);
	}
	/* one rotation, or no sweeps: the plain order */
	on.rotations = 1;
	on.steps_per_position = off.steps_per_position = 3 + 600 + 4;
	off.rotations = 1;
	for (uint64_t id = 0; id < on.steps_per_position; id++) {
		struct plan_step a, b;
		CHECK_OK(plan_step(&on, id, 960, 540, 640, 640, &a));
		CHECK_OK(plan_step(&off, id, 960, 540, 640, 640, &b));
		CHECK(!strcmp(a.stem, b.stem));
	}
}

static void test_sweep_offset(void)
{
	struct plan_sweep d = {"d", {0.6, 0.8}, 10, 4};
	struct plan_sweep m = {"m", {-1, 0}, 4, 4};

	/* range of x.d over a 100 x 50 monitor is [0, 100] */
	CHECK_NEAR(plan_sweep_offset(&d, 0, 100, 50), 5, 1e-12);
	CHECK_NEAR(plan_sweep_offset(&d, 9, 100, 50), 95, 1e-12);
	/* negative direction: range [-100, 0] */
	CHECK_NEAR(plan_sweep_offset(&m, 0, 100, 50), -87.5, 1e-12);
}

struct bad_case {
	const char *json;
	const char *expect; /* substring of the message */
};

static void test_bad_plans(void)
{
	static const struct bad_case cases[] = {
		{"{\"format\":\"x\",\"version\":1}", "format"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":2,\"name\":\"a\"}", "version"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\",\"bogus\":1}",
		 "bogus"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":0,\"step_deg\":5}}",
		 "turntable.positions"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10,5]}}",
		 "ascending"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10]}}",
		 "no stage"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10],\"mode\":\"auto\"}}",
		 "exposure.mode: \"auto\" is not fixed or adaptive"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10],\"mode\":\"adaptive\",\"target_rel_sd\":0}}",
		 "exposure.target_rel_sd"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10],\"mode\":\"adaptive\",\"mask_frac\":2}}",
		 "exposure.mask_frac"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10]},"
		 "\"envmatte\":{\"cameras\":[0],\"sweeps\":[{\"name\":\"h\",\"direction\":[1,1],"
		 "\"count\":3,\"sigma_px\":2}]}}",
		 "unit vector"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10]},"
		 "\"reflectance\":{\"cameras\":[0,0],\"rotations\":2,\"rotation_step_deg\":5,"
		 "\"lights\":[0]}}",
		 "twice"},
		{"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"a\","
		 "\"turntable\":{\"positions\":2,\"step_deg\":5},"
		 "\"exposure\":{\"bracket_us\":[10]},"
		 "\"alpha\":{\"cameras\":[0],\"backdrops\":[{\"wavelength_px\":-3,"
		 "\"direction\":[1,0]}]}}",
		 "alpha.backdrops[0].wavelength_px"},
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		json_error_t je;
		json_t *doc = json_loads(cases[i].json, 0, &je);
		struct plan p;
		struct vt_err err = {{0}};
		CHECK(doc != NULL);
		if (!doc)
			continue;
		CHECK(plan_parse(doc, "t.json", &p, &err) < 0);
		if (!strstr(err.msg, cases[i].expect) || !strstr(err.msg, "t.json")) {
			printf("  case %zu: message \"%s\" lacks \"%s\"\n", i, err.msg,
			       cases[i].expect);
			CHECK(0);
		}
		json_decref(doc);
	}
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_paper_counts);
	RUN(test_demo_enumeration);
	RUN(test_between_sweeps);
	RUN(test_sweep_offset);
	RUN(test_bad_plans);
	return check_done();
}
