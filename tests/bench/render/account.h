/*
 * tests/bench/render/account.h — bench_render's light accounting (--diag,
 * --account-spool, --truth-noise, --sampled-ceiling): the render and the truth
 * split by the parts of the map the rig samples.
 */
#ifndef VT_BENCH_RENDER_ACCOUNT_H
#define VT_BENCH_RENDER_ACCOUNT_H

#include "tests/bench/render/judge.h"

/* The render split by part: RND_N_OUT terms x COV_N_PARTS parts, and their sums. */
struct light_split {
	struct vt_image term[COV_N_PARTS];      /* W x H x 3 RND_N_OUT: rnd_opts.term_out */
	struct vt_image part;                   /* W x H x 3 COV_N_PARTS: the render per part */
};

/* --truth-noise (account-spool) */
extern bool g_truth_noise;
/* --sampled-ceiling (account-spool) */
extern bool g_sampled_ceiling;

void light_split_free(struct light_split *ls);
int render_parts(struct rnd_model *m, const struct vt_image *env0, const uint8_t *label,
			const struct rig_camera *cam, double tt, struct light_split *ls,
			struct vt_err *err);
int sum_parts(const struct vt_image *im, unsigned parts, struct vt_image *out);
void print_accounting(FILE *f, const char *sc, const char *view, const char *envn,
			     const struct vt_image *tparts, const struct light_split *ls,
			     const size_t box[4], const struct vt_image *foam, unsigned covered,
			     double foam_lum[3]);
void print_classes(FILE *f, const char *sc, const char *view, const char *envn,
			  const struct vt_image *tparts, const struct light_split *ls, const size_t box[4],
			  const struct vt_image *talpha, unsigned covered);
void print_speckle(FILE *f, const char *sc, const char *vn, const char *envn,
			  struct rnd_model *m, const struct env_map *env, const struct rig_camera *cam,
			  double tt, const struct vt_image *truth, const size_t box[4]);
int account_spool(const char *spool, const char *sc, const char *env_name, const char *view_list,
			 int spp);

#endif
