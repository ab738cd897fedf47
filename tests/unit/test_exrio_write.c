/*
 * Unit tests of lib/exrio's gathered writes: files far larger than the write
 * buffer (each piece gathered, the buffer flushed when full and when the
 * chunk table is rewritten at the end), tiled and scanline, half and float,
 * every compression, read back bit for bit; a one-pixel file; and a chunk
 * that ZIP does not shrink by a single byte (OpenEXRCore 3.1.5 stored it as
 * deflate bytes that readers take for raw pixels: garbage and NaN on read).
 */
#include "tests/unit/check.h"

#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/exrio.h"
#include "lib/image.h"

static float value(size_t k)
{
	/* exactly representable as a half: small integers over a power of two */
	return (float)((k * 2654435761u) % 2048) / 64.0f;
}

static void roundtrip(size_t w, size_t h, bool tiled, bool half, enum exrio_compression comp)
{
	static const char *const names[] = {"R", "G", "B", "flags"};
	struct vt_image im = {0}, back = {0};
	struct vt_err err = {{0}};
	struct exrio_write_opts o = {tiled, 64, 32, half, comp};
	char path[4096];
	struct stat sb;

	snprintf(path, sizeof(path), "%s/w%zux%zu-%d%d%d.exr", check_tmpdir(), w, h, tiled, half,
		 (int)comp);
	CHECK_OK(img_alloc(&im, w, h, 4, &err));
	for (size_t k = 0; k < img_count(&im); k++)
		im.data[k] = value(k);
	CHECK_OK(exrio_write(path, &im, names, &o, &err));
	CHECK(stat(path, &sb) == 0 && sb.st_size > 0);
	CHECK_OK(exrio_read(path, names, 4, &back, &err));
	CHECK(back.width == w && back.height == h && back.channels == 4);
	if (back.data && back.width == w && back.height == h && back.channels == 4)
		CHECK(memcmp(back.data, im.data, img_count(&im) * sizeof(float)) == 0);
	img_free(&im);
	img_free(&back);
}

static void test_large_files(void)
{
	/* 1000 x 700 x 4 floats: 11 MB uncompressed, 44 buffers' worth */
	for (int t = 0; t < 2; t++)
		for (int c = 0; c < 3; c++)
			roundtrip(1000, 700, t, false, (enum exrio_compression)c);
	roundtrip(1000, 700, true, true, EXRIO_ZIP);
}

static void test_small_files(void)
{
	roundtrip(1, 1, false, false, EXRIO_NONE);
	roundtrip(1, 1, true, true, EXRIO_ZIP);
	roundtrip(64, 48, true, true, EXRIO_ZIP);
}

/*
 * 32 x 16 RGB floats (one ZIP chunk) with `bits` random low mantissa bits:
 * seed 1046 with 14 bits deflates to exactly the packed size, found by a
 * search over seeds; its neighbours are near misses either way.
 */
static void fill_marginal(struct vt_image *img, uint32_t seed)
{
	uint32_t s = seed * 2654435761u;
	int bits = 8 + (int)(seed % 16);
	for (size_t i = 0; i < img_count(img); i++) {
		float v = 0.25f + 0.5f * (float)(i % 7) / 7.0f;
		uint32_t u;
		s = s * 1664525u + 1013904223u;
		memcpy(&u, &v, 4);
		u ^= (s >> 8) & ((1u << bits) - 1);
		memcpy(&img->data[i], &u, 4);
	}
}

static void test_incompressible_chunk(void)
{
	struct exrio_write_opts lay[] = { { false, 0, 0, false, EXRIO_ZIP },
					  { true, 32, 16, false, EXRIO_ZIP } };
	struct vt_image im = {0}, back = {0};
	struct vt_err err = {{0}};
	char path[4096];

	snprintf(path, sizeof(path), "%s/marginal.exr", check_tmpdir());
	CHECK_OK(img_alloc(&im, 32, 16, 3, &err));
	for (uint32_t seed = 1042; seed <= 1050; seed++)
		for (size_t l = 0; l < 2; l++) {
			fill_marginal(&im, seed);
			CHECK_OK(exrio_write_rgb(path, &im, &lay[l], &err));
			int rc = exrio_read_rgb(path, &back, &err);
			bool same = !rc && !memcmp(back.data, im.data, img_count(&im) * sizeof(float));
			CHECK(same);
			if (!same)
				printf("  seed %u, %s: rc %d %s\n", seed, l ? "tiled" : "scanline", rc,
				       rc ? err.msg : "read back differs");
			img_free(&back);
		}
	img_free(&im);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_large_files);
	RUN(test_small_files);
	RUN(test_incompressible_chunk);
	return check_done();
}
