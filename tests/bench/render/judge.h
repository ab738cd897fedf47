/*
 * tests/bench/render/judge.h — bench_render's judge (--judge, --judge-views):
 * every scene in every map at the judged views against the truth and its
 * coverage ceiling; the maps by name; the truth of a view split by part.
 */
#ifndef VT_BENCH_RENDER_JUDGE_H
#define VT_BENCH_RENDER_JUDGE_H

#include "tests/bench/render/measure.h"

/* The parts of the map the model samples (render/coverage.h), and the lights its plan lit. */
struct judge_cov {
	unsigned covered;
	size_t n;
	int light[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
	double rot[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
};

/* --truth-cosine-only: the judge's truth without the map's light samples (trace.c nee_env), for A/B */
extern bool g_truth_cosine_only;
/* the truth's seed (--truth-noise renders it again at seed 2) */
extern uint64_t g_truth_seed;
/* --judge-views: the error budget per judged view */
extern bool g_judge_views;
/* --truth-seeds N (1 or 2, default 2): with 2, each truth is rendered again at
 * seed 2 for the noise-corrected table (judge.c judge_noise) */
extern int g_truth_seeds;
/* --judge --env a,b: those maps only */
extern const char *g_judge_env_only;

int judge_env_load(const char *name, struct env_map *env, struct vt_err *err);
int judge_cov_of(const char *spool, const struct rnd_model *m, struct judge_cov *jc,
			struct vt_err *err);
int judge_truth(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
		       const struct vcase *v, const struct env_map *env, int spp, struct vt_image *tparts,
		       struct vt_image *talpha, uint8_t **label, struct vt_err *err);
int judge_all(const char *build, bool quick, size_t w, size_t h, size_t positions,
		     size_t rotations, const char *only_scene);

#endif
