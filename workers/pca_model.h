/*
 * pca_model — one viewpoint's reflectance images as the PCA stage stores
 * them (paper §5.4, §6.1; workers/pca.h makes them): per stored 8x8 RGB block
 * the mean over the n light images, k principal components and n x k
 * coefficients; its file pca.bin (workers/pca-format.md); and its use, for
 * the renderer and the tests: an image reconstructed, or all of them relit
 * at once in coefficient space (eq. 6): with weights w[j][c] per image and
 * channel, a block relit is mean * sum_j w_j + sum_i (sum_j w_j coef[j][i]) PC_i,
 * never reconstructing the n images. Nothing here depends on how the
 * components were fitted.
 *
 * Workload: pca_relight once per view and environment map (16k blocks of a
 * 1-megapixel view, k ~ 5: milliseconds); pca.bin read once per view.
 */
#ifndef VT_PCA_MODEL_H
#define VT_PCA_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"

#define PCA_BLOCK 8
#define PCA_DIM (PCA_BLOCK * PCA_BLOCK * 3) /* 192 */
#define PCA_MAX_IMAGES 1024

struct pca_block {
	uint32_t bx, by;        /* block column and row (pixels bx*8, by*8) */
	uint32_t k;             /* components kept, 0..min(192, n) */
	float *mean;            /* 192 */
	float *pc;              /* k x 192 (component i at pc + i*192) */
	float *coef;            /* n x k (image j at coef + j*k) */
	double rms_error;       /* this block's RMS reconstruction error, radiance */
};

struct pca_model {
	uint32_t width, height; /* image size, pixels */
	uint32_t n_images;
	int32_t *light;         /* n: light index of image j */
	float *rotation_deg;    /* n: arc rotation of image j */
	size_t n_blocks;
	struct pca_block *block; /* n_blocks, by row then column; owned */
	double mean_radiance;   /* over all stored values */
	double rms_bound;       /* the bound B, radiance */
	bool noise_from_captures; /* fit only: the floor came from the captures' variance */
	double noise_rms;       /* fit only: RMS of the noise floor over the stored values
				 * (0: none; not in pca.bin) */
	double rms_error;       /* achieved global RMS error, radiance */
	bool global_budget;
	size_t band_rows;       /* fit only: rows of all n images held at a time */
	size_t band_bytes;      /* fit only: the band buffer, bytes (the memory bound) */
	size_t band_reads;      /* fit only: bands read (all passes) */
	size_t n_redone;        /* fit only: blocks whose provisional k was too small */
};

/* Free what m owns (m may be NULL or zeroed). */
void pca_free(struct pca_model *m);

/* Image j reconstructed (W x H x 3, allocated here; blocks not stored are 0). */
int pca_reconstruct(const struct pca_model *m, size_t j, struct vt_image *out,
		    struct vt_err *err);

/*
 * Relight in coefficient space (eq. 6): out = sum_j w[3j + c] * image_j in
 * channel c, computed from the means, coefficients and components only.
 * out: W x H x 3, allocated here.
 */
int pca_relight(const struct pca_model *m, const double *w, struct vt_image *out,
		struct vt_err *err);

/* Stored floats (means + components + coefficients) vs the raw blocks' floats. */
double pca_compression_ratio(const struct pca_model *m);
double pca_mean_k(const struct pca_model *m);

/* pca.bin (workers/pca-format.md): atomic write; read validates and names the fault. */
int pca_write(const char *path, const struct pca_model *m, struct vt_err *err);
int pca_read(const char *path, struct pca_model *m, struct vt_err *err);

#endif
