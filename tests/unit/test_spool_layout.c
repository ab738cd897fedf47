/*
 * Unit tests of lib/spool_layout: every path inside a spool as DESIGN §3
 * spells it (table-driven), and NULL, with the path cut short and
 * terminated, when it does not fit.
 */
#include <string.h>

#include "lib/spool_layout.h"
#include "tests/unit/check.h"

static void test_paths(void)
{
	char b[15][256];
	const struct {
		const char *got, *want;
	} t[] = {
		{ sl_viewpoint_dir("/s/x", 3, 4, b[0], 256), "/s/x/captures/p003/c4" },
		{ sl_viewpoint_dir("/s/x", 1234, 10, b[1], 256), "/s/x/captures/p1234/c10" },
		{ sl_fit_dir("/s/x", 0, 0, b[2], 256), "/s/x/fit/p000/c0" },
		{ sl_fit_dir("sp", 17, 5, b[3], 256), "sp/fit/p017/c5" },
		{ sl_tree_dir("/s/x", SL_CAPTURES, b[4], 256), "/s/x/captures" },
		{ sl_viewpoint_named("/s/x", SL_FIT, "p7", "c1", b[5], 256), "/s/x/fit/p7/c1" },
		{ sl_path("/s/x", SL_MODEL, b[6], 256), "/s/x/model" },
		{ sl_path("/s/x", SL_HULL, b[7], 256), "/s/x/model/hull.bin" },
		{ sl_path("/s/x", SL_PLAN, b[8], 256), "/s/x/plan.json" },
		{ sl_path("/s/x", SL_RIG, b[9], 256), "/s/x/rig.json" },
		{ sl_path("/s/x", SL_JOURNAL, b[10], 256), "/s/x/journal" },
		{ sl_path("/s/x", SL_JOBS_JOURNAL, b[11], 256), "/s/x/jobs.journal" },
		{ sl_path("/s/x", SL_COMPLETE, b[12], 256), "/s/x/model/complete.json" },
		{ sl_path("/s/x", SL_JOB_LOCKS, b[13], 256), "/s/x/jobs.locks" },
	};
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++) {
		CHECK(t[i].got == b[i]);
		CHECK(t[i].got && !strcmp(t[i].got, t[i].want));
	}
	/* exactly fitting, then one byte short */
	CHECK(sl_path("/s", SL_HULL, b[14], sizeof("/s/model/hull.bin")) == b[14]);
	CHECK(sl_path("/s", SL_HULL, b[14], sizeof("/s/model/hull.bin") - 1) == NULL);
	CHECK(!strcmp(b[14], "/s/model/hull.bi"));
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_paths);
	return check_done();
}
