/*
 * tests/bench/render/spool.h — bench_render's spools: their names and building
 * (bench_spool, --plan, --env-back/--env-bottom), hull build times, and the
 * judged views of a scan (judge_views).
 */
#ifndef VT_BENCH_RENDER_SPOOL_H
#define VT_BENCH_RENDER_SPOOL_H

#include "tests/bench/render/measure.h"

#define JUDGE_CAPTURED 6
#define JUDGE_NOVEL 8
#define JUDGE_VIEWS (JUDGE_CAPTURED + JUDGE_NOVEL)

/* --plan FILE */
extern const char *bench_plan;
/* --env-back, --env-bottom: the cameras (bit c: rig camera c) sweeping each monitor in the spools */
extern unsigned g_em_back, g_em_bottom;

struct rig_camera between(const struct rig *rig, int a, int b, size_t w, size_t h);
void hull72(const struct rig *rig0, const struct scene *scene, size_t w, size_t h);
void hull_demo(void);
void em_list(unsigned set, char *json, size_t nj, char *tag, size_t nt);
int em_parse(const char *opt, const char *s, unsigned *set);
void bench_spool(const char *build, const char *sc, size_t w, size_t h, size_t positions,
			size_t rotations, bool bottom, char *spool, size_t ns, char *cmd, size_t nc);
size_t judge_views(const struct rig *rig, size_t positions, double step, size_t w, size_t h,
			  struct vcase *vc);

#endif
