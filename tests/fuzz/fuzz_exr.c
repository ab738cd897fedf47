/*
 * fuzz_exr — the EXR read path (lib/exrio.h) over OpenEXRCore.
 *
 * exrio_info on the bytes; a header that reads has a positive size, 1..32
 * channels with names and known pixel types, and tiles of positive size if
 * tiled. Then (for images of at most 2^24 values, so that a forged header
 * cannot make the harness allocate gigabytes: exrio_read's own cap is
 * IMG_MAX_BYTES) every channel is read whole, R, G, B are read, and a small
 * region is read: each read either fails with a message or gives an image of
 * the size asked, and the region holds exactly the whole read's pixels there
 * (bit for bit), having decoded no more chunks than the file has.
 */
#include "tests/fuzz/fuzz.h"

#include "lib/exrio.h"
#include "lib/image.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct exrio_info info;
	struct vt_image all = { 0 }, rgb = { 0 }, reg = { 0 };
	struct vt_err err = { { 0 } };
	const char *path;
	size_t x, y, w, h, chunks = 0, cells;
	int rc, rc_all;

	if (size > (1u << 20))
		return 0;
	path = fuzz_write("in.exr", data, size);
	memset(&info, 0, sizeof(info));
	rc = exrio_info(path, &info, &err);
	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
		return 0;
	}
	FUZZ_CHECK(info.width >= 1 && info.height >= 1, "size %zux%zu", info.width, info.height);
	FUZZ_CHECK(info.n_channels >= 1 && info.n_channels <= EXRIO_MAX_CHANNELS, "%zu channels",
		   info.n_channels);
	for (size_t c = 0; c < info.n_channels; c++)
		FUZZ_CHECK(FUZZ_STR_OK(info.channel[c]) && info.channel_type[c] >= 0 &&
				   info.channel_type[c] <= 2,
			   "channel %zu", c);
	if (info.tiled)
		FUZZ_CHECK(info.tile_w >= 1 && info.tile_h >= 1, "tile %zux%zu", info.tile_w,
			   info.tile_h);
	if (!img_mul_ok(info.width, info.height, info.n_channels + 3, &cells) || cells > (1u << 24))
		return 0;

	rc_all = exrio_read(path, NULL, 0, &all, &err);
	if (rc_all)
		FUZZ_CHECK_ERR(rc_all, &err);
	else
		FUZZ_CHECK(all.width == info.width && all.height == info.height &&
				   all.channels == info.n_channels && all.data,
			   "read %zux%zux%zu", all.width, all.height, all.channels);

	memset(&err, 0, sizeof(err));
	rc = exrio_read_rgb(path, &rgb, &err);
	if (rc)
		FUZZ_CHECK_ERR(rc, &err);
	else
		FUZZ_CHECK(rgb.width == info.width && rgb.height == info.height && rgb.channels == 3,
			   "rgb %zux%zux%zu", rgb.width, rgb.height, rgb.channels);

	x = info.width / 3;
	y = info.height / 2;
	w = info.width - x < 5 ? info.width - x : 5;
	h = info.height - y < 3 ? info.height - y : 3;
	memset(&err, 0, sizeof(err));
	rc = exrio_read_region(path, NULL, 0, x, y, w, h, &reg, &chunks, &err);
	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
	} else {
		FUZZ_CHECK(reg.width == w && reg.height == h && reg.channels == info.n_channels,
			   "region %zux%zux%zu", reg.width, reg.height, reg.channels);
		if (info.tiled)
			FUZZ_CHECK(chunks <= ((info.width + info.tile_w - 1) / info.tile_w) *
						     ((info.height + info.tile_h - 1) / info.tile_h) * 64,
				   "%zu chunks decoded", chunks);
		else
			FUZZ_CHECK(chunks <= info.height, "%zu chunks decoded", chunks);
		if (!rc_all)
			for (size_t j = 0; j < h; j++)
				FUZZ_CHECK(!memcmp(reg.data + j * w * reg.channels,
						   all.data + ((y + j) * info.width + x) * all.channels,
						   w * reg.channels * sizeof(float)),
					   "region row %zu differs from the whole read", j);
	}
	img_free(&reg);
	img_free(&rgb);
	img_free(&all);
	return 0;
}
