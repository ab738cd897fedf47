/*
 * fuzz_plan — scan plans (plan.h).
 *
 * plan_load on the bytes as a file. A plan that loads keeps every count
 * within the limits plan.h states (positions, bracket ascending, backdrops,
 * sweeps, lights, tile size), its stage cameras in range, and enumerates:
 * the first, a middle and the last step are consistent (id, position, index,
 * stage, cameras triggered among the stage's, a file name), and the step
 * after the last is -VT_ERANGE. A plan that does not load says why.
 */
#include "tests/fuzz/fuzz.h"

#include <math.h>

/* plan.h may move from daemon/ to lib/: this is the one place that names it */
#if __has_include("lib/plan.h")
#include "lib/plan.h"
#else
#include "daemon/plan.h"
#endif

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static void check_step(const struct plan *p, uint64_t id)
{
	struct plan_step st;
	const struct plan_stage_cfg *sc;
	int rc = plan_step(p, id, 960, 540, 960, 540, &st);

	FUZZ_CHECK(rc == 0, "plan_step(%llu) = %d", (unsigned long long)id, rc);
	FUZZ_CHECK(st.id == id && st.pos == id / p->steps_per_position &&
			   st.k == id % p->steps_per_position && st.pos < p->positions,
		   "step %llu numbered %llu (pos %zu k %zu)", (unsigned long long)id,
		   (unsigned long long)st.id, st.pos, st.k);
	FUZZ_CHECK(st.stage >= PLAN_ALPHA && st.stage < PLAN_N_STAGES, "stage %d", (int)st.stage);
	sc = &p->stage[st.stage];
	FUZZ_CHECK(sc->enabled, "step %llu in a disabled stage", (unsigned long long)id);
	FUZZ_CHECK(st.n_cameras >= 1 && st.n_cameras <= PLAN_MAX_CAMERAS, "%zu cameras",
		   st.n_cameras);
	for (size_t i = 0; i < st.n_cameras; i++) {
		bool in_stage = false;
		for (size_t j = 0; j < sc->n_cameras; j++)
			in_stage |= sc->camera[j] == st.camera[i];
		FUZZ_CHECK(in_stage, "camera %d is not one of the stage's", st.camera[i]);
		FUZZ_CHECK(plan_step_has_camera(p, &st, st.camera[i]), "has_camera");
	}
	FUZZ_CHECK(FUZZ_STR_OK(st.stem) && st.stem[0] && FUZZ_STR_OK(st.image.file) &&
			   st.image.file[0] && !strchr(st.image.file, '/'),
		   "file name \"%.60s\"", st.image.file);
	FUZZ_CHECK(isfinite(st.turntable_deg) && isfinite(st.arc_deg), "angles");
	FUZZ_CHECK(st.light >= -1 && st.light < 64, "light %d", st.light);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct plan p;
	struct vt_err err = { { 0 } };
	struct plan_step st;
	const char *path;
	uint64_t total;
	int rc;

	if (size > (1u << 18))
		return 0;
	path = fuzz_write("plan.json", data, size);
	rc = plan_load(path, &p, &err);
	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
		return 0;
	}
	FUZZ_CHECK(FUZZ_STR_OK(p.name), "name");
	FUZZ_CHECK(p.positions >= 1 && p.positions <= PLAN_MAX_POSITIONS, "%zu positions",
		   p.positions);
	FUZZ_CHECK(p.n_bracket >= 1 && p.n_bracket <= PLAN_MAX_BRACKET, "bracket of %zu",
		   p.n_bracket);
	for (size_t i = 0; i < p.n_bracket; i++)
		FUZZ_CHECK(p.bracket_us[i] > 0 && (i == 0 || p.bracket_us[i] > p.bracket_us[i - 1]),
			   "bracket not ascending");
	FUZZ_CHECK(p.single_us > 0 && isfinite(p.step_deg) && isfinite(p.start_deg), "exposure");
	FUZZ_CHECK(p.n_backdrops <= PLAN_MAX_BACKDROPS && p.n_sweeps <= PLAN_MAX_SWEEPS &&
			   p.n_lights <= PLAN_MAX_LIGHTS && p.rotations <= PLAN_MAX_ROTATIONS,
		   "a count past its limit");
	FUZZ_CHECK(p.tile_px >= 16 && p.tile_px <= 1024, "tile %zu", p.tile_px);
	for (size_t s = 0; s < p.n_sweeps; s++) {
		const struct plan_sweep *sw = &p.sweep[s];
		FUZZ_CHECK(sw->count >= 1 && sw->count <= PLAN_MAX_SWEEP_COUNT && sw->sigma_px > 0 &&
				   FUZZ_STR_OK(sw->name),
			   "sweep %zu", s);
		FUZZ_CHECK(fabs(hypot(sw->dir[0], sw->dir[1]) - 1) < 1e-6, "sweep %zu direction", s);
		FUZZ_CHECK(isfinite(plan_sweep_offset(sw, sw->count - 1, 960, 540)), "offset");
	}
	for (size_t b = 0; b < p.n_backdrops; b++)
		FUZZ_CHECK(p.backdrop[b].wavelength_px > 0 &&
				   fabs(hypot(p.backdrop[b].dir[0], p.backdrop[b].dir[1]) - 1) < 1e-6,
			   "backdrop %zu", b);
	for (int s = 0; s < PLAN_N_STAGES; s++) {
		FUZZ_CHECK(p.stage[s].n_cameras <= PLAN_MAX_CAMERAS, "stage %d cameras", s);
		for (size_t i = 0; i < p.stage[s].n_cameras; i++)
			FUZZ_CHECK(p.stage[s].camera[i] >= 0 &&
					   p.stage[s].camera[i] < PLAN_MAX_CAMERAS,
				   "stage %d camera %d", s, p.stage[s].camera[i]);
	}
	total = plan_total_steps(&p);
	FUZZ_CHECK(total == (uint64_t)p.positions * p.steps_per_position, "total %llu",
		   (unsigned long long)total);
	if (total) {
		check_step(&p, 0);
		check_step(&p, total / 2);
		check_step(&p, total - 1);
	}
	FUZZ_CHECK(plan_step(&p, total, 960, 540, 960, 540, &st) == -VT_ERANGE,
		   "the step after the last");
	FUZZ_CHECK(plan_total_images(&p) <= plan_total_exposures(&p), "images vs exposures");
	return 0;
}
