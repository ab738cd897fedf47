/*
 * Unit tests of daemon/plan's envmatte "monitors" field: which envmatte
 * cameras sweep which monitor (good plans and their steps; bad fields with
 * messages that name them).
 */
#include <stdio.h>
#include <string.h>

#include "lib/plan.h"
#include "lib/rig.h"
#include "tests/unit/check.h"

#define HEAD                                                                         \
	"{\"format\":\"vitrine-scan-plan\",\"version\":1,\"name\":\"m\","            \
	"\"turntable\":{\"positions\":2,\"step_deg\":90},\"exposure\":{\"bracket_us\":[10, 20]},"
#define SWEEPS                                                                       \
	"\"sweeps\":[{\"name\":\"h\",\"direction\":[1,0],\"count\":4,\"sigma_px\":8},"  \
	"{\"name\":\"v\",\"direction\":[0,1],\"count\":3,\"sigma_px\":8}]"

static int parse(const char *text, struct plan *p, struct vt_err *err)
{
	json_error_t je;
	json_t *doc = json_loads(text, 0, &je);
	if (!doc) {
		printf("  bad test JSON: %s\n", je.text);
		return -1;
	}
	int rc = plan_parse(doc, "t.json", p, err);
	json_decref(doc);
	return rc;
}

/* Cameras 0, 4, 5 on the back monitor, 4 and 5 also on the bottom one. */
static void test_both_monitors(void)
{
	struct plan p;
	struct vt_err err = { { 0 } };
	int rc = parse(HEAD "\"envmatte\":{\"cameras\":[0,4,5],\"monitors\":{\"back\":[0,4,5],"
			    "\"bottom\":[5,4]},\"black\":true," SWEEPS "},"
			    "\"reflectance\":{\"cameras\":[0,1],\"rotations\":1,"
			    "\"rotation_step_deg\":0,\"lights\":[0]}}",
		       &p, &err);
	CHECK_OK(rc);
	if (rc) {
		printf("  %s\n", err.msg);
		return;
	}
	CHECK(p.steps_per_position == 1 + 7 + 7 + 1);
	CHECK(plan_total_steps(&p) == 2 * 16);
	/* black on 3 cameras, back sweeps on 3, bottom sweeps on 2, the light on 2 */
	CHECK(plan_total_images(&p) == 2 * (3 + 7 * 3 + 7 * 2 + 2));
	CHECK(plan_total_exposures(&p) == 2 * 2 * (3 + 7 * 3 + 7 * 2 + 2));
	struct plan_step s;
	/* position 1: black, 7 back sweeps, 7 bottom sweeps, the light */
	CHECK_OK(plan_step(&p, 16 + 0, 960, 540, 640, 360, &s));
	CHECK(!strcmp(s.stem, "black") && s.n_cameras == 3 && plan_step_has_camera(&p, &s, 0));
	CHECK_OK(plan_step(&p, 16 + 1, 960, 540, 640, 360, &s));
	CHECK(!strcmp(s.stem, "sweep-h-000") && s.back.kind == PAT_SWEEP &&
	      s.bottom.kind == PAT_BLACK && s.image.monitor == RIG_BACK);
	CHECK(plan_step_has_camera(&p, &s, 0) && plan_step_has_camera(&p, &s, 4) &&
	      !plan_step_has_camera(&p, &s, 1));
	CHECK_NEAR(s.back.offset_px, 960.0 / 8, 1e-9);
	CHECK_OK(plan_step(&p, 16 + 8, 960, 540, 640, 360, &s));
	CHECK(!strcmp(s.stem, "bottom-sweep-h-000") && !strcmp(s.image.file, "bottom-sweep-h-000.exr"));
	CHECK(s.back.kind == PAT_BLACK && s.bottom.kind == PAT_SWEEP && s.image.monitor == RIG_BOTTOM &&
	      s.image.kind == CS_SWEEP && s.image.pat.kind == PAT_SWEEP && s.hdr);
	CHECK(!plan_step_has_camera(&p, &s, 0) && plan_step_has_camera(&p, &s, 4) &&
	      plan_step_has_camera(&p, &s, 5) && s.n_cameras == 2);
	CHECK_NEAR(s.bottom.offset_px, 640.0 / 8, 1e-9);
	CHECK_OK(plan_step(&p, 16 + 14, 960, 540, 640, 360, &s));
	CHECK(!strcmp(s.stem, "bottom-sweep-v-002"));
	CHECK_NEAR(s.bottom.offset_px, 360.0 * 2.5 / 3, 1e-9);
	CHECK_OK(plan_step(&p, 16 + 15, 960, 540, 640, 360, &s));
	CHECK(s.stage == PLAN_REFLECTANCE && s.n_cameras == 2 && plan_step_has_camera(&p, &s, 1));
}

/* No "monitors": every envmatte camera on the back monitor, as before; bottom only is allowed. */
static void test_defaults_and_bottom_only(void)
{
	struct plan p;
	struct vt_err err = { { 0 } };
	CHECK_OK(parse(HEAD "\"envmatte\":{\"cameras\":[0,4],\"monitor\":\"back\"," SWEEPS "}}", &p, &err));
	CHECK(p.steps_per_position == 7 && p.n_env_cameras[RIG_BACK] == 2 &&
	      p.n_env_cameras[RIG_BOTTOM] == 0);
	CHECK(plan_total_images(&p) == 2 * 7 * 2);
	/* the paper's text: the lower camera on the back, the upper ones on the bottom */
	CHECK_OK(parse(HEAD "\"envmatte\":{\"cameras\":[0,4,5],\"monitors\":{\"back\":[0],"
			    "\"bottom\":[4,5]}," SWEEPS "}}",
		       &p, &err));
	CHECK(p.steps_per_position == 14 && plan_total_images(&p) == 2 * (7 * 1 + 7 * 2));
	CHECK_OK(parse(HEAD "\"envmatte\":{\"cameras\":[4],\"monitors\":{\"bottom\":[4]}," SWEEPS "}}",
		       &p, &err));
	struct plan_step s;
	CHECK_OK(plan_step(&p, 0, 960, 540, 640, 360, &s));
	CHECK(!strcmp(s.stem, "bottom-sweep-h-000") && s.image.monitor == RIG_BOTTOM);
}

static void test_bad_monitors(void)
{
	static const struct {
		const char *json, *expect;
	} cases[] = {
		{ HEAD "\"envmatte\":{\"cameras\":[0,4],\"monitors\":{\"back\":[0,4],\"bottom\":[5]}," SWEEPS "}}",
		  "envmatte.monitors.bottom[0]: camera 5 is not one of envmatte.cameras" },
		{ HEAD "\"envmatte\":{\"cameras\":[0,4],\"monitors\":{\"back\":[0]}," SWEEPS "}}",
		  "envmatte camera 4 sweeps no monitor" },
		{ HEAD "\"envmatte\":{\"cameras\":[0],\"monitor\":\"back\",\"monitors\":{\"back\":[0]}," SWEEPS "}}",
		  "either \"monitor\" or \"monitors\"" },
		{ HEAD "\"envmatte\":{\"cameras\":[0],\"monitors\":{\"side\":[0]}," SWEEPS "}}", "side" },
		{ HEAD "\"envmatte\":{\"cameras\":[0],\"monitors\":{\"back\":[]}," SWEEPS "}}",
		  "envmatte.monitors.back" },
		{ HEAD "\"envmatte\":{\"cameras\":[0],\"monitors\":{\"back\":[0,0]}," SWEEPS "}}", "twice" },
		{ HEAD "\"envmatte\":{\"cameras\":[0],\"monitors\":[0]," SWEEPS "}}",
		  "envmatte.monitors: must be an object" },
		{ HEAD "\"envmatte\":{\"cameras\":[0],\"monitor\":\"bottom\"," SWEEPS "}}",
		  "envmatte.monitor: must be \"back\"" },
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		struct plan p;
		struct vt_err err = { { 0 } };
		CHECK(parse(cases[i].json, &p, &err) < 0);
		if (!strstr(err.msg, cases[i].expect) || !strstr(err.msg, "t.json")) {
			printf("  case %zu: message \"%s\" lacks \"%s\"\n", i, err.msg, cases[i].expect);
			CHECK(0);
		}
	}
}

/* The shipped paper plan sweeps the bottom monitor for the upper cameras. */
static void test_paper_plan(void)
{
	struct plan p;
	struct vt_err err = { { 0 } };
	CHECK_OK(plan_load("etc/plans/paper.json", &p, &err));
	CHECK(p.n_env_cameras[RIG_BACK] == 3 && p.n_env_cameras[RIG_BOTTOM] == 2);
	CHECK(p.env_camera[RIG_BOTTOM][0] == 4 && p.env_camera[RIG_BOTTOM][1] == 5);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_both_monitors);
	RUN(test_defaults_and_bottom_only);
	RUN(test_bad_monitors);
	RUN(test_paper_plan);
	return check_done();
}
