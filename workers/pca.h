/*
 * pca — the reflectance-image PCA stage (paper §5.4, §6.1): the fit.
 *
 * The n light images of a viewpoint (4 lights x 11 arc rotations = 44) are cut
 * into 8x8 RGB blocks; each block is a 192 x n matrix X (column j = image j,
 * rows (y * 8 + x) * 3 + c, zero beyond the image). Per block: the mean over
 * the images, then the SVD of the centred matrix A (column-major; workspace
 * allocated once per worker thread):
 *   X = mean 1^T + sum_i s_i u_i v_i^T,   PC_i = u_i,   coef[j][i] = s_i v_i[j]
 * (paper eq. 5: gamma = coefficients, V = components). For n <= 192 it comes
 * from the n x n Gram matrix A^T A = V diag(s^2) V^T (BLAS dsyrk, LAPACK
 * dsyevd; u_i = A v_i / s_i, column by column so u_i does not depend on k):
 * ~10x fewer flops than dgesdd, the eigenvalues accurate to eps ||A||^2 (far
 * below any RMS budget), the kept components orthonormal to ~eps s_0^2/s_k^2;
 * otherwise, or if dsyevd fails, LAPACK dgesdd, then dgesvd. OpenBLAS runs
 * single-threaded inside the fit (our threads split the blocks; its own
 * threads on such small matrices only contend and make sums' order vary).
 *
 * Rank per block from the RMS bound B = rms_rel * mean radiance of all values
 * in the stored blocks (default 1 %). Two schemes (`global_budget`):
 *  - per block (default): each block keeps the smallest k with its own RMS
 *    error sqrt(sum_{i>k} s_i^2 / (192 n)) <= B, so every block, and hence the
 *    whole view, is within the bound;
 *  - global: the discarded energy of the whole view may reach B^2 * N (N all
 *    stored values): the globally smallest trailing s_i^2 are dropped first
 *    (a prefix per block, since s is sorted), which is the fewest components
 *    for the bound; blocks may then individually exceed it.
 * A block constant over the images has k = 0; rank-deficient blocks (one
 * light only) get their true rank. Blocks with no object pixel (mask) are not
 * stored.
 *
 * Noise floor (on wherever the captures carry the HDR merge's variance:
 * pca_run reads their "variance" channels with the bands and uses the mean
 * over the images as noise_var, `noise_from_captures`; elsewhere the rank
 * rule is the bound alone). If the caller
 * knows the captures' noise, as one level `noise_rms` (radiance RMS per
 * value) and/or a per-pixel variance image `noise_var` (W x H x 1 or 3, the
 * same for every image; a block's floor f^2 is its mean), each block's rank
 * is the fewest components whose discarded energy is within B^2 per value
 * plus what the noise puts in the discarded directions: f^2 (rows - k)(n - 1
 * - k) for k components of a rows x n block less its mean, and 3 of that
 * chi^2's standard deviations, sqrt(2 q (rows - k)(n - 1 - k)) with q the
 * mean square of the variance (global budget: the sum of max(B^2, f^2) over
 * the values, as before). The signal the rank leaves is then within B as
 * without noise, and the components below the noise, which only model it,
 * are left: a low-rank signal plus noise gets the signal's rank instead of
 * min(192, n), and the reconstruction is nearer the noise-free radiance than
 * the data is. (max(B, f) as the residual's target let the signal's error
 * grow to ~f sqrt(k (rows + n) / (rows n)): under noise 10x B it dropped
 * components of 3.5 B, test_pca/test_noise_rank_heavy.) A component whose
 * energy is below the noise's spread cannot be told from it: where f >> B
 * the rank is below the noise-free captures' (tests/bench/bench_fit.sh
 * --noisy; bench_fit pcaoracle: the noise measured against noise-free
 * captures gives the same k as the merge's variance). Blocks whose floor is
 * above B are over the bound against the data by design; rms_bound stays B,
 * so they are counted as over it. pca.bin does not record the floor (format
 * unchanged). The noise is not estimated from the data: where it is sparse
 * and uneven (the simulator's Monte Carlo fireflies through rough glass) a
 * block's trailing spectrum does not measure it (pure noise, (seed 1 - seed
 * 2) / sqrt 2, spreads 83x in energy per block where Marchenko-Pastur puts
 * white noise within 2.7x, and a median-singular-value threshold keeps 2.8
 * of its 11 components at 160x120, 18 of 43 at 640x480); and one level for
 * a view of uneven noise truncates the quiet blocks' signal. Measured in
 * tests/bench/bench_pca_noise.sh.
 *
 * The model it makes, its file pca.bin and relighting in coefficient space
 * are workers/pca_model.h.
 *
 * Memory: images are read by bands (pca_run below), never whole; per block
 * the r singular values are kept until the ranks are known.
 *
 * Workload: a 1-megapixel view of 44 images (16k blocks) in <= 5 s on 2 cores
 * (tests/bench/bench_pca.sh).
 */
#ifndef VT_PCA_H
#define VT_PCA_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/capture_set.h"
#include "lib/error.h"
#include "lib/image.h"
#include "workers/pca_model.h"

#define PCA_MAX_BAND 256        /* band rows at most (a file's tile height, rounded up to 8) */

struct pca_opts {
	double rms_rel;         /* bound relative to the mean radiance (default 0.01) */
	double noise_rms;       /* noise floor, radiance RMS per value (default 0: none) */
	const struct vt_image *noise_var; /* per-pixel noise variance, W x H x 1 or 3 (NULL: none) */
	bool noise_from_captures; /* pca_run: noise_var from the light images' variance
				   * channels where all carry them and noise_var is NULL
				   * (default true) */
	bool global_budget;     /* allocate the error budget over the view (default false) */
	int threads;            /* 0: par_threads() */
};

void pca_opts_default(struct pca_opts *o);


/*
 * Fit n images (all W x H x 3). mask (W x H x 1, > 0.5 = object) selects the
 * blocks to store; NULL stores every block. light/rotation (may be NULL) are
 * recorded per image. Free with pca_free. Errors: no images, size mismatch,
 * non-finite values, LAPACK failure (named block).
 */
int pca_fit(const struct vt_image *img, size_t n, const int *light, const double *rotation_deg,
	    const struct vt_image *mask, const struct pca_opts *o, struct pca_model *m,
	    struct vt_err *err);

/*
 * The stage over a capture set's "light" images, blocks from an optional mask.
 * Reads bands of rows (one tile row of the EXR files, rounded up to a multiple
 * of 8, so no chunk is decoded twice in a pass; 8 rows for pca_fit's
 * in-memory images) of all n images at a time: the memory is n x band x W x 3
 * floats (38 MiB for 44 images 1184 wide in 64-row bands, against 529 MiB of
 * whole images), and bands with no stored block are not read. Per-block
 * budget (default): one pass computes the singular values and keeps the
 * components for a provisional k from half the mean radiance of the bands
 * before (every component in the first band); once the bound is known the
 * components are truncated, and the rare block whose k grew is redone in a
 * second pass over its bands only. Global budget: a values pass, then a
 * components pass. Either way the result equals the two-pass fit exactly.
 */
int pca_run(const struct capture_set *cs, const struct vt_image *mask, const struct pca_opts *o,
	    struct pca_model *m, struct vt_err *err);


#endif
