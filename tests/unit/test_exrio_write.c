/*
 * Unit tests of lib/exrio's gathered writes: files far larger than the write
 * buffer (each piece gathered, the buffer flushed when full and when the
 * chunk table is rewritten at the end), tiled and scanline, half and float,
 * every compression, read back bit for bit; and a one-pixel file.
 */
#include "tests/unit/check.h"

#include <stdint.h>
#include <stdio.h>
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

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_large_files);
	RUN(test_small_files);
	return check_done();
}
