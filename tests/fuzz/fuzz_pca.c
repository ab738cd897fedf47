/*
 * fuzz_pca — pca.bin (workers/pca.h, workers/pca-format.md).
 *
 * Each input is read as it is and with its header, payload and index CRCs
 * recomputed (the payload CRCs where the index places the payloads inside
 * the file), so the checks behind the CRCs are reached. A model that reads
 * has a size of 1..65536 a side, 1..PCA_MAX_IMAGES images, blocks inside the
 * image with k <= min(192, n) and finite means; a small one is then
 * reconstructed and relit (both must succeed). A failed read says why.
 */
#include "tests/fuzz/fuzz.h"

#include <math.h>

#include "lib/image.h"
#include "workers/pca.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static void fix_crcs(unsigned char *b, size_t n)
{
	uint64_t imgs, nb, meta, ix;

	if (n < 64)
		return;
	fuzz_fix_crc(b, n, 0, 60, 60);
	imgs = fuzz_get_u32(b + 24);
	nb = fuzz_get_u32(b + 36);
	meta = 8 * imgs;
	ix = 64 + meta;
	if (imgs > n || nb > n || ix + 24 * nb + 4 > n)
		return;
	for (uint64_t i = 0; i < nb; i++) {
		unsigned char *e = b + ix + 24 * i;
		uint64_t k = fuzz_get_u32(e + 8), off = fuzz_get_u64(e + 16);
		uint64_t len = 4 * (192 + 192 * k + imgs * k);
		if (k <= 192 && off <= n && len <= n - off)
			fuzz_put_u32(e + 12, vt_crc32(0, b + off, (size_t)len));
	}
	fuzz_fix_crc(b, n, 64, (size_t)(meta + 24 * nb), (size_t)(ix + 24 * nb));
}

static void check(const unsigned char *data, size_t size)
{
	struct pca_model m;
	struct vt_image out = { 0 };
	struct vt_err err = { { 0 } };
	const char *path = fuzz_write("pca.bin", data, size);
	int rc = pca_read(path, &m, &err);

	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
		return;
	}
	FUZZ_CHECK(m.width >= 1 && m.width <= 65536 && m.height >= 1 && m.height <= 65536,
		   "size %ux%u", m.width, m.height);
	FUZZ_CHECK(m.n_images >= 1 && m.n_images <= PCA_MAX_IMAGES, "%u images", m.n_images);
	FUZZ_CHECK(m.n_blocks <= (size_t)((m.width + 7) / 8) * ((m.height + 7) / 8), "%zu blocks",
		   m.n_blocks);
	for (size_t b = 0; b < m.n_blocks; b++) {
		const struct pca_block *bl = &m.block[b];
		FUZZ_CHECK(bl->bx * 8 < m.width && bl->by * 8 < m.height, "block %zu at (%u, %u)", b,
			   bl->bx, bl->by);
		FUZZ_CHECK(bl->k <= m.n_images && bl->k <= PCA_DIM, "block %zu k %u", b, bl->k);
		FUZZ_CHECK(bl->mean && bl->pc && bl->coef, "block %zu arrays", b);
		for (size_t r = 0; r < PCA_DIM; r++)
			FUZZ_CHECK(isfinite(bl->mean[r]), "block %zu mean %zu", b, r);
	}
	if ((size_t)m.width * m.height <= (1u << 16) && m.n_blocks <= 1024) {
		double *w = calloc(3 * (size_t)m.n_images, sizeof(*w));
		rc = pca_reconstruct(&m, m.n_images - 1, &out, &err);
		FUZZ_CHECK(rc == 0 && out.width == m.width && out.height == m.height &&
				   out.channels == 3,
			   "pca_reconstruct: %s", err.msg);
		img_free(&out);
		if (w) {
			for (size_t j = 0; j < 3 * (size_t)m.n_images; j++)
				w[j] = 1.0 / (double)(j + 1);
			rc = pca_relight(&m, w, &out, &err);
			FUZZ_CHECK(rc == 0 && out.width == m.width && out.height == m.height,
				   "pca_relight: %s", err.msg);
			img_free(&out);
			free(w);
		}
	}
	pca_free(&m);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	fuzz_with_fixed_crcs(data, size, (4u << 20), check, fix_crcs);
	return 0;
}
