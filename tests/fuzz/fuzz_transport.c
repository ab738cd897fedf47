/*
 * fuzz_transport — scansim's transport.bin (tests/sim/transport.h, README.md there).
 *
 * Each input is read as it is and with both CRCs recomputed (the header's,
 * and the data CRC over everything between the header and the last 4
 * bytes), so the checks behind the CRCs are reached. A transport that loads
 * has a size of 1..16384 a side, offsets from 0 to n_samples that never
 * decrease, every sample's target in range for its kind and finite weights;
 * a small one then synthesises a frame. A failed load says why.
 */
#include "tests/fuzz/fuzz.h"

#include <math.h>

#include "lib/image.h"
#include "tests/sim/transport.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static void fix_crcs(unsigned char *b, size_t n)
{
	if (n < 256)
		return;
	fuzz_fix_crc(b, n, 0, 248, 248);
	if (n >= 260)
		fuzz_fix_crc(b, n, 256, n - 260, n - 4);
}

static void check(const unsigned char *data, size_t size)
{
	struct transport tr;
	struct vt_err err = { { 0 } };
	const char *path = fuzz_write("transport.bin", data, size);
	int rc = tr_load(path, &tr, &err);
	size_t npix;

	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
		return;
	}
	FUZZ_CHECK(tr.width >= 1 && tr.width <= 16384 && tr.height >= 1 && tr.height <= 16384,
		   "size %ux%u", tr.width, tr.height);
	FUZZ_CHECK(FUZZ_STR_OK(tr.scene), "scene");
	npix = (size_t)tr.width * tr.height;
	FUZZ_CHECK(tr.offset[0] == 0 && tr.offset[npix] == tr.n_samples, "offset ends");
	for (size_t p = 0; p < npix; p++)
		FUZZ_CHECK(tr.offset[p] <= tr.offset[p + 1], "offsets decrease at %zu", p);
	for (uint64_t i = 0; i < tr.n_samples; i++) {
		uint32_t kind = tr.sample[i].target >> TR_KIND_SHIFT;
		uint32_t t = tr.sample[i].target & TR_TEXEL_MASK;
		FUZZ_CHECK(kind <= TR_LIGHT, "sample %llu kind %u", (unsigned long long)i, kind);
		if (kind == TR_LIGHT)
			FUZZ_CHECK(t < (uint64_t)tr.n_lights * tr.n_arc, "light slot %u", t);
		else
			FUZZ_CHECK(t < (uint64_t)tr.mon_w[kind] * tr.mon_h[kind], "texel %u", t);
		for (int c = 0; c < 3; c++)
			FUZZ_CHECK(isfinite(tr.sample[i].w[c]), "weight");
	}
	if (npix <= (1u << 16) && tr.n_samples <= (1u << 20) &&
	    (uint64_t)tr.mon_w[0] * tr.mon_h[0] <= (1u << 20) &&
	    (uint64_t)tr.mon_w[1] * tr.mon_h[1] <= (1u << 20)) {
		struct vt_image mon[2] = { { 0 } }, out = { 0 };
		const struct vt_image *mp[2] = { NULL, NULL };
		float *level = calloc(3 * ((size_t)tr.n_lights * tr.n_arc + 1), sizeof(float));
		for (int k = 0; k < 2; k++)
			if (tr.mon_w[k] && tr.mon_h[k] &&
			    img_alloc(&mon[k], tr.mon_w[k], tr.mon_h[k], 3, NULL) == 0) {
				for (size_t i = 0; i < (size_t)tr.mon_w[k] * tr.mon_h[k] * 3; i++)
					mon[k].data[i] = 0.5f;
				mp[k] = &mon[k];
			}
		if (level && img_alloc(&out, tr.width, tr.height, 3, NULL) == 0) {
			for (size_t i = 0; i < 3 * (size_t)tr.n_lights * tr.n_arc; i++)
				level[i] = 1;
			/* a sample on a monitor given as NULL is black: allowed */
			rc = tr_synthesize(&tr, mp, level, &out, 1, &err);
			FUZZ_CHECK(rc == 0, "tr_synthesize: %s", err.msg);
		}
		img_free(&out);
		img_free(&mon[0]);
		img_free(&mon[1]);
		free(level);
	}
	tr_free(&tr);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	fuzz_with_fixed_crcs(data, size, (4u << 20), check, fix_crcs);
	return 0;
}
