/*
 * Unit tests of lib/exrio: bit-exact round trips (scanline/tiled, half/float,
 * NONE/ZIP/PIZ, 1/3/4 channels, odd sizes), uint channels and arbitrary names,
 * region reads that decode only the overlapping chunks, bad input (truncated,
 * corrupt, absurd size, missing channel, not EXR, empty), and a real DWAB light
 * probe from npm @pmndrs/assets.
 *
 * Probes: tests/fetch-probes.sh decodes @pmndrs/assets 1.7.0 hdri/NAME.exr.js
 * (each `export default 'data:application/exr;base64,...'`) into
 * .cache/probes/NAME.exr. Found there: apartment bridge city dawn esplanade
 * forest hall lab lobby night park sky studio sunrise sunset venice warehouse
 * workshop — all 512x256, channels B,G,R half, DWAB ("dwa, medium scanline
 * blocks", 256 lines per chunk), scanline, 100-313 kB each.
 *
 * `test_exrio --write-samples DIR` writes the sample files that
 * tests/integration/exr_tools.sh checks with exrheader and OpenCV: for each
 * NAME.exr a NAME.f32 (raw little-endian float32, interleaved, channels in the
 * order listed) and a line "NAME W H C CH1,CH2,..." in DIR/manifest.txt.
 * `test_exrio --dump-rgb IN OUT` writes R,G,B of IN as raw float32 and prints
 * "W H 3" (the script compares a DWAB probe with OpenCV's decoding).
 * `test_exrio --poke FILE X Y CHANNEL VALUE` rewrites FILE with one sample
 * set to VALUE (strtof: "nan", "inf", "-inf", numbers), keeping its channels,
 * tiling, pixel type and ZIP/PIZ/NONE compression (the integration tests put
 * a NaN into a capture this way).
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <openexr.h>
#include <stdint.h>
#include <sys/stat.h>

#include "lib/exrcpp.h"
#include "lib/exrio.h"
#include "lib/image.h"

static const char *tmpdir_;

static const char *tpath(const char *name)
{
	static char buf[8][512];
	static int i;

	i = (i + 1) % 8;
	snprintf(buf[i], sizeof(buf[i]), "%s/%s", tmpdir_, name);
	return buf[i];
}

/* Values on a 1/64 grid in [-5, 11): exactly representable as half. */
static void fill_half_exact(struct vt_image *img)
{
	for (size_t y = 0; y < img->height; y++)
		for (size_t x = 0; x < img->width; x++)
			for (size_t c = 0; c < img->channels; c++)
				img_px(img, x, y)[c] =
					(float)((int)((x * 7 + y * 13 + c * 29) % 1024) - 320) /
					64.0f;
}

/* Values using all float mantissa bits (not representable as half). */
static void fill_float(struct vt_image *img)
{
	for (size_t y = 0; y < img->height; y++)
		for (size_t x = 0; x < img->width; x++)
			for (size_t c = 0; c < img->channels; c++)
				img_px(img, x, y)[c] =
					(float)(sin(0.37 * (double)x + 1.1 * (double)c) *
						exp(0.05 * (double)y)) * 3.14159f;
}

static bool same_bits(const struct vt_image *a, const struct vt_image *b)
{
	return a->width == b->width && a->height == b->height && a->channels == b->channels &&
	       a->data && b->data && memcmp(a->data, b->data, img_count(a) * sizeof(float)) == 0;
}

/* The crop [x, x+w) x [y, y+h) of full equals region. */
static bool is_crop(const struct vt_image *full, const struct vt_image *region, size_t x,
		    size_t y)
{
	if (!region->data || region->channels != full->channels)
		return false;
	for (size_t yy = 0; yy < region->height; yy++)
		if (memcmp(img_px(region, 0, yy), img_px(full, x, y + yy),
			   region->width * region->channels * sizeof(float)) != 0)
			return false;
	return true;
}

static const char *const names1[] = { "Y" };
static const char *const names3[] = { "R", "G", "B" };
static const char *const names4[] = { "R", "G", "B", "A" };

static const char *const *names_for(size_t n)
{
	return n == 1 ? names1 : n == 3 ? names3 : names4;
}

static void test_roundtrip_matrix(void)
{
	static const enum exrio_compression comps[] = { EXRIO_NONE, EXRIO_ZIP, EXRIO_PIZ };
	static const int comp_value[] = { EXR_COMPRESSION_NONE, EXR_COMPRESSION_ZIP,
					  EXR_COMPRESSION_PIZ };
	static const size_t nch[] = { 1, 3, 4 };
	int cases = 0, good = 0;

	for (int tiled = 0; tiled < 2; tiled++)
		for (int half = 0; half < 2; half++)
			for (size_t ci = 0; ci < 3; ci++)
				for (size_t ni = 0; ni < 3; ni++) {
					struct exrio_write_opts o = { tiled != 0, 16, 16, half != 0,
								      comps[ci] };
					struct vt_image src, back;
					struct exrio_info info;
					struct vt_err err = { "" };
					char name[64];
					size_t n = nch[ni];
					const char *p;
					bool ok = true;

					snprintf(name, sizeof(name), "rt-%d-%d-%zu-%zu.exr", tiled,
						 half, ci, n);
					p = tpath(name);
					cases++;
					CHECK_OK(img_alloc(&src, 67, 45, n, NULL));
					if (half)
						fill_half_exact(&src);
					else
						fill_float(&src);
					int rc = exrio_write(p, &src, names_for(n), &o, &err);
					if (rc) {
						printf("  %s: write: %s\n", name, vt_err_msg(&err, rc));
						ok = false;
					}
					rc = ok ? exrio_info(p, &info, &err) : -1;
					if (rc == 0) {
						ok = ok && info.width == 67 && info.height == 45 &&
						     info.tiled == (tiled != 0) &&
						     info.compression == comp_value[ci] &&
						     info.n_channels == n &&
						     info.channel_type[0] ==
							     (half ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT);
						if (tiled)
							ok = ok && info.tile_w == 16 && info.tile_h == 16;
						/* file order is alphabetical */
						for (size_t k = 1; k < info.n_channels; k++)
							ok = ok && strcmp(info.channel[k - 1],
									  info.channel[k]) < 0;
					} else {
						ok = false;
					}
					rc = ok ? exrio_read(p, names_for(n), n, &back, &err) : -1;
					if (rc == 0) {
						ok = ok && same_bits(&src, &back);
						img_free(&back);
					} else {
						ok = false;
						printf("  %s: read: %s\n", name, vt_err_msg(&err, rc));
					}
					if (ok)
						good++;
					else
						printf("  round trip failed: %s\n", name);
					unlink(p);
					img_free(&src);
				}
	CHECK(cases == 36);
	CHECK(good == cases);
}

static void test_read_all_channels_in_file_order(void)
{
	struct vt_image src, back;
	struct vt_err err = { "" };
	const char *p = tpath("order.exr");

	CHECK_OK(img_alloc(&src, 9, 5, 4, NULL));
	fill_float(&src);
	CHECK_OK(exrio_write(p, &src, names4, NULL, &err)); /* R G B A */
	CHECK_OK(exrio_read(p, NULL, 0, &back, &err));     /* file order: A B G R */
	CHECK(back.channels == 4);
	if (back.data)
		for (size_t i = 0; i < 9 * 5; i++) {
			CHECK(back.data[i * 4 + 0] == src.data[i * 4 + 3]);
			CHECK(back.data[i * 4 + 1] == src.data[i * 4 + 2]);
			CHECK(back.data[i * 4 + 2] == src.data[i * 4 + 1]);
			CHECK(back.data[i * 4 + 3] == src.data[i * 4 + 0]);
		}
	img_free(&back);
	/* a subset, in the caller's order, twice over */
	static const char *const sub[] = { "G", "A", "G" };
	CHECK_OK(exrio_read(p, sub, 3, &back, &err));
	if (back.data)
		CHECK(back.data[5 * 3 + 0] == src.data[5 * 4 + 1] &&
		      back.data[5 * 3 + 1] == src.data[5 * 4 + 3] &&
		      back.data[5 * 3 + 2] == src.data[5 * 4 + 1]);
	img_free(&back);
	img_free(&src);
}

static void test_any_channel_names(void)
{
	static const char *const names[] = { "diffuse.R", "Z", "alpha", "a_very_long_channel_name_over_31_bytes" };
	struct exrio_write_opts o = { true, 8, 8, false, EXRIO_PIZ };
	struct vt_image src, back;
	struct exrio_info info;
	struct vt_err err = { "" };
	const char *p = tpath("names.exr");

	CHECK_OK(img_alloc(&src, 13, 11, 4, NULL));
	fill_float(&src);
	CHECK_OK(exrio_write(p, &src, names, &o, &err));
	CHECK_OK(exrio_info(p, &info, &err));
	CHECK(info.n_channels == 4);
	CHECK(strcmp(info.channel[0], "Z") == 0);
	CHECK(strcmp(info.channel[1], "a_very_long_channel_name_over_31_bytes") == 0);
	CHECK(strcmp(info.channel[2], "alpha") == 0);
	CHECK(strcmp(info.channel[3], "diffuse.R") == 0);
	CHECK_OK(exrio_read(p, names, 4, &back, &err));
	CHECK(same_bits(&src, &back));
	img_free(&back);
	img_free(&src);
}

/* A file with a uint channel "ID" and a half channel "H", written with OpenEXRCore directly. */
static int write_uint_file(const char *path, int w, int h)
{
	exr_context_t ctx;
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
	uint32_t *ids = malloc((size_t)w * h * sizeof(uint32_t));
	uint16_t *hs = malloc((size_t)w * h * sizeof(uint16_t));
	int part, spc, rc;

	for (int i = 0; i < w * h; i++) {
		ids[i] = (uint32_t)i * 977u + 3u; /* below 2^24: exact as float */
		hs[i] = (uint16_t)(0x3c00 + (i % 512)); /* 1 + k/1024 */
	}
	rc = exr_start_write(&ctx, path, EXR_WRITE_FILE_DIRECTLY, &init);
	rc = rc ? rc : exr_add_part(ctx, NULL, EXR_STORAGE_SCANLINE, &part);
	rc = rc ? rc : exr_initialize_required_attr_simple(ctx, part, w, h, EXR_COMPRESSION_ZIPS);
	rc = rc ? rc : exr_add_channel(ctx, part, "ID", EXR_PIXEL_UINT, EXR_PERCEPTUALLY_LINEAR, 1, 1);
	rc = rc ? rc : exr_add_channel(ctx, part, "H", EXR_PIXEL_HALF, EXR_PERCEPTUALLY_LINEAR, 1, 1);
	rc = rc ? rc : exr_write_header(ctx);
	rc = rc ? rc : exr_get_scanlines_per_chunk(ctx, part, &spc);
	for (int y = 0; y < h && !rc; y += spc) {
		exr_chunk_info_t ci;

		rc = exr_write_scanline_chunk_info(ctx, part, y, &ci);
		rc = rc ? rc : (y == 0 ? exr_encoding_initialize(ctx, part, &ci, &enc)
				       : exr_encoding_update(ctx, part, &ci, &enc));
		for (int c = 0; c < enc.channel_count && !rc; c++) {
			bool is_id = strcmp(enc.channels[c].channel_name, "ID") == 0;
			size_t bpe = is_id ? 4 : 2;

			enc.channels[c].encode_from_ptr =
				is_id ? (const uint8_t *)(ids + (size_t)y * w)
				      : (const uint8_t *)(hs + (size_t)y * w);
			enc.channels[c].user_pixel_stride = (int32_t)bpe;
			enc.channels[c].user_line_stride = (int32_t)(bpe * (size_t)w);
		}
		if (!rc && y == 0)
			rc = exr_encoding_choose_default_routines(ctx, part, &enc);
		rc = rc ? rc : exr_encoding_run(ctx, part, &enc);
	}
	exr_encoding_destroy(ctx, &enc);
	int frc = exr_finish(&ctx);
	free(ids);
	free(hs);
	return rc ? rc : frc;
}

static void test_uint_and_half_channels(void)
{
	static const char *const names[] = { "ID", "H" };
	struct vt_image img;
	struct exrio_info info;
	struct vt_err err = { "" };
	const char *p = tpath("uint.exr");

	CHECK(write_uint_file(p, 23, 7) == 0);
	CHECK_OK(exrio_info(p, &info, &err));
	CHECK(info.n_channels == 2 && info.channel_type[0] == EXR_PIXEL_HALF &&
	      info.channel_type[1] == EXR_PIXEL_UINT);
	CHECK(info.compression == EXR_COMPRESSION_ZIPS);
	CHECK_OK(exrio_read(p, names, 2, &img, &err));
	if (img.data)
		for (int i = 0; i < 23 * 7; i++) {
			CHECK(img.data[2 * i] == (float)((uint32_t)i * 977u + 3u));
			CHECK(img.data[2 * i + 1] == 1.0f + (float)(i % 512) / 1024.0f);
		}
	img_free(&img);
}


/*
 * A half RGB file in any compression OpenEXRCore 3.1 can encode (RLE, ZIPS,
 * PXR24, B44, B44A as well as ours), written with OpenEXRCore directly.
 */
static int write_core_half(const char *path, exr_compression_t comp, bool tiled,
			   const struct vt_image *img, int ox, int oy)
{
	exr_attr_box2i_t dw;
	exr_context_t ctx;
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
	int w = (int)img->width, h = (int)img->height, part, rc, cw, ch;
	bool first = true;

	dw.min.x = ox;
	dw.min.y = oy;
	dw.max.x = ox + w - 1;
	dw.max.y = oy + h - 1;
	rc = exr_start_write(&ctx, path, EXR_WRITE_FILE_DIRECTLY, &init);
	rc = rc ? rc : exr_add_part(ctx, NULL, tiled ? EXR_STORAGE_TILED : EXR_STORAGE_SCANLINE,
				    &part);
	rc = rc ? rc : exr_initialize_required_attr_simple(ctx, part, w, h, comp);
	rc = rc ? rc : exr_set_data_window(ctx, part, &dw);
	if (!rc && tiled)
		rc = exr_set_tile_descriptor(ctx, part, 16, 16, EXR_TILE_ONE_LEVEL,
					     EXR_TILE_ROUND_DOWN);
	for (int c = 0; c < 3 && !rc; c++)
		rc = exr_add_channel(ctx, part, names3[c], EXR_PIXEL_HALF,
				     EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
	rc = rc ? rc : exr_write_header(ctx);
	if (tiled) {
		cw = ch = 16;
	} else {
		cw = w;
		rc = rc ? rc : exr_get_scanlines_per_chunk(ctx, part, &ch);
	}
	for (int y = 0; y < h && !rc; y += ch)
		for (int x = 0; x < w && !rc; x += cw) {
			exr_chunk_info_t ci;

			rc = tiled ? exr_write_tile_chunk_info(ctx, part, x / cw, y / ch, 0, 0, &ci)
				   : exr_write_scanline_chunk_info(ctx, part, oy + y, &ci);
			rc = rc ? rc : (first ? exr_encoding_initialize(ctx, part, &ci, &enc)
					      : exr_encoding_update(ctx, part, &ci, &enc));
			for (int c = 0; c < enc.channel_count && !rc; c++) {
				const char *nm = enc.channels[c].channel_name;
				int k = nm[0] == 'R' ? 0 : nm[0] == 'G' ? 1 : 2;

				enc.channels[c].encode_from_ptr =
					(const uint8_t *)(img_px(img, (size_t)x, (size_t)y) + k);
				enc.channels[c].user_data_type = EXR_PIXEL_FLOAT;
				enc.channels[c].user_bytes_per_element = 4;
				enc.channels[c].user_pixel_stride = 12;
				enc.channels[c].user_line_stride = 12 * w;
			}
			if (!rc && first)
				rc = exr_encoding_choose_default_routines(ctx, part, &enc);
			first = false;
			rc = rc ? rc : exr_encoding_run(ctx, part, &enc);
		}
	exr_encoding_destroy(ctx, &enc);
	int frc = exr_finish(&ctx);
	return rc ? rc : frc;
}

static void test_core_compressions(void)
{
	static const struct {
		exr_compression_t comp;
		bool tiled;
		bool lossless;
		size_t lines; /* per scanline block */
		int ox, oy;   /* data window origin */
	} cases[] = {
		{ EXR_COMPRESSION_ZIPS, false, true, 1, -3, 7 }, { EXR_COMPRESSION_ZIP, false, true, 16, 5, -9 },
		{ EXR_COMPRESSION_ZIP, true, true, 16, -20, 33 },
		{ EXR_COMPRESSION_RLE, false, true, 1, 0, 0 },    { EXR_COMPRESSION_ZIPS, false, true, 1, 0, 0 },
		{ EXR_COMPRESSION_PXR24, false, true, 16, 0, 0 }, { EXR_COMPRESSION_B44, false, false, 32, 0, 0 },
		{ EXR_COMPRESSION_B44A, false, false, 32, 0, 0 }, { EXR_COMPRESSION_RLE, true, true, 1, 0, 0 },
		{ EXR_COMPRESSION_PXR24, true, true, 16, 0, 0 },  { EXR_COMPRESSION_B44, true, false, 32, 0, 0 },
	};
	struct vt_image src, back, reg;
	struct exrio_info info;
	struct vt_err err = { "" };

	CHECK_OK(img_alloc(&src, 67, 45, 3, NULL));
	fill_half_exact(&src);
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		char name[64];
		const char *p;
		size_t chunks = 0;
		double worst = 0;

		snprintf(name, sizeof(name), "core-%zu.exr", i);
		p = tpath(name);
		if (write_core_half(p, cases[i].comp, cases[i].tiled, &src, cases[i].ox,
				    cases[i].oy) != 0) {
			printf("  OpenEXRCore cannot write %s\n", name);
			CHECK(0);
			continue;
		}
		CHECK_OK(exrio_info(p, &info, &err));
		CHECK(info.compression == (int)cases[i].comp && info.tiled == cases[i].tiled);
		CHECK(info.x0 == cases[i].ox && info.y0 == cases[i].oy);
		CHECK(info.width == 67 && info.height == 45);
		int rc = exrio_read(p, names3, 3, &back, &err);
		CHECK(rc == 0);
		if (rc) {
			printf("  %s: %s\n", exrio_compression_name((int)cases[i].comp),
			       vt_err_msg(&err, rc));
			continue;
		}
		for (size_t k = 0; k < img_count(&src); k++) {
			double d = fabs((double)back.data[k] - src.data[k]);
			worst = d > worst ? d : worst;
		}
		/*
		 * The OpenEXR C++ library (lib/exrcpp, exrio's fallback for
		 * DWAA/DWAB) must decode the file bit for bit as Core does.
		 * Lossy B44 (4x4 blocks; our data jumps from 11 to -5 at its
		 * wrap) must stay near the source, the rest equal it.
		 */
		struct vt_image cpp;
		size_t cpp_chunks = 0;
		CHECK_OK(img_alloc(&cpp, 67, 45, 3, NULL));
		CHECK_OK(exrcpp_read_region(p, cases[i].tiled, cases[i].lines, names3, 3, 0, 0, 67,
					    45, cpp.data, &cpp_chunks, &err));
		CHECK(same_bits(&cpp, &back));
		CHECK(cpp_chunks == (cases[i].tiled ? 15 : (45 + cases[i].lines - 1) / cases[i].lines));
		img_free(&cpp);
		if (cases[i].lossless)
			CHECK(same_bits(&src, &back));
		else
			CHECK(worst < 4.0);
		CHECK_OK(exrio_read_region(p, names3, 3, 17, 18, 10, 9, &reg, &chunks, &err));
		CHECK(is_crop(&back, &reg, 17, 18));
		/* rows 18..26: tile row 1 (x 17..26: tile column 1), or the blocks holding them */
		CHECK(chunks == (cases[i].tiled ? 1 : 26 / cases[i].lines - 18 / cases[i].lines + 1));
		printf("  %s %s at (%d, %d): max |error| %.3g, region read %zu chunks\n",
		       exrio_compression_name((int)cases[i].comp),
		       cases[i].tiled ? "tiled" : "scanline", info.x0, info.y0, worst, chunks);
		img_free(&reg);
		img_free(&back);
	}
	img_free(&src);
}

static void test_region_reads(void)
{
	struct exrio_write_opts tiled = { true, 16, 16, true, EXRIO_ZIP };
	struct exrio_write_opts scan = { false, 0, 0, false, EXRIO_ZIP }; /* 16 lines/chunk */
	struct vt_image src, full, reg;
	struct vt_err err = { "" };
	const char *pt = tpath("region-tiled.exr"), *ps = tpath("region-scan.exr");
	size_t chunks = 99;

	CHECK_OK(img_alloc(&src, 67, 45, 3, NULL));
	fill_half_exact(&src);
	CHECK_OK(exrio_write(pt, &src, names3, &tiled, &err));
	CHECK_OK(exrio_write(ps, &src, names3, &scan, &err));

	CHECK_OK(exrio_read_region(pt, names3, 3, 0, 0, 67, 45, &full, &chunks, &err));
	CHECK(chunks == 15); /* 5 x 3 tiles */
	CHECK(same_bits(&src, &full));

	/* exactly one tile */
	CHECK_OK(exrio_read_region(pt, names3, 3, 16, 16, 16, 16, &reg, &chunks, &err));
	CHECK(chunks == 1);
	CHECK(is_crop(&full, &reg, 16, 16));
	img_free(&reg);
	/* part of one tile */
	CHECK_OK(exrio_read_region(pt, names3, 3, 49, 33, 5, 3, &reg, &chunks, &err));
	CHECK(chunks == 1);
	CHECK(is_crop(&full, &reg, 49, 33));
	img_free(&reg);
	/* a 16x16 region straddling 2x2 tiles */
	CHECK_OK(exrio_read_region(pt, names3, 3, 10, 10, 16, 16, &reg, &chunks, &err));
	CHECK(chunks == 4);
	CHECK(is_crop(&full, &reg, 10, 10));
	img_free(&reg);
	/* the ragged bottom-right edge tile (64..66 x 32..44) */
	CHECK_OK(exrio_read_region(pt, names3, 3, 64, 32, 3, 13, &reg, &chunks, &err));
	CHECK(chunks == 1);
	CHECK(is_crop(&full, &reg, 64, 32));
	img_free(&reg);

	/* scanline ZIP: 16-line blocks */
	CHECK_OK(exrio_read_region(ps, names3, 3, 5, 20, 30, 10, &reg, &chunks, &err));
	CHECK(chunks == 1);
	CHECK(is_crop(&full, &reg, 5, 20));
	img_free(&reg);
	CHECK_OK(exrio_read_region(ps, names3, 3, 0, 10, 67, 20, &reg, &chunks, &err));
	CHECK(chunks == 2);
	CHECK(is_crop(&full, &reg, 0, 10));
	img_free(&reg);

	/* outside the image */
	CHECK(exrio_read_region(pt, names3, 3, 60, 0, 8, 1, &reg, &chunks, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, pt) != NULL && strstr(err.msg, "outside") != NULL);
	CHECK(reg.data == NULL);
	CHECK(exrio_read_region(pt, names3, 3, 0, 0, 0, 1, &reg, NULL, &err) == -VT_ERANGE);
	img_free(&full);
	img_free(&src);
}

static int copy_prefix(const char *from, const char *to, size_t len)
{
	FILE *f = fopen(from, "rb"), *g = fopen(to, "wb");
	int rc = 0;

	if (!f || !g) {
		rc = -1;
	} else {
		char buf[4096];
		size_t n;

		while (len && (n = fread(buf, 1, len < sizeof(buf) ? len : sizeof(buf), f)) > 0) {
			fwrite(buf, 1, n, g);
			len -= n;
		}
	}
	if (f)
		fclose(f);
	if (g && fclose(g))
		rc = -1;
	return rc;
}

static long file_size(const char *p)
{
	struct stat st;

	return stat(p, &st) == 0 ? (long)st.st_size : -1;
}

/* Read must fail with a message naming the file, and leave no image. */
static int expect_fail(const char *p, const char *const *names, size_t n, const char *needle)
{
	struct vt_image img;
	struct vt_err err = { "" };
	int rc = exrio_read(p, names, n, &img, &err);

	if (rc == 0 || img.data != NULL || !strstr(err.msg, p) ||
	    (needle && !strstr(err.msg, needle))) {
		printf("  %s: rc %d msg \"%s\" (wanted failure mentioning \"%s\")\n", p, rc,
		       err.msg, needle ? needle : "");
		img_free(&img);
		return 0;
	}
	printf("  as expected: %s\n", err.msg);
	return rc;
}

static void test_bad_input(void)
{
	struct exrio_write_opts zip = { false, 0, 0, false, EXRIO_ZIP };
	/* half, smooth data: chunks compress (an incompressible chunk is stored raw) */
	struct exrio_write_opts tiled = { true, 16, 16, true, EXRIO_ZIP };
	struct exrio_write_opts piz = { true, 16, 16, true, EXRIO_PIZ };
	struct vt_image src;
	struct exrio_info info;
	struct vt_err err = { "" };
	char good[512], goodt[512];
	const char *p;
	long size;

	snprintf(good, sizeof(good), "%s", tpath("good.exr"));
	snprintf(goodt, sizeof(goodt), "%s", tpath("good-tiled.exr"));
	CHECK_OK(img_alloc(&src, 67, 45, 3, NULL));
	fill_half_exact(&src); /* compressible: ZIP chunks are not stored raw */
	CHECK_OK(exrio_write(good, &src, names3, &zip, &err));
	{
		struct vt_image smooth;
		CHECK_OK(img_alloc(&smooth, 67, 45, 3, NULL));
		fill_half_exact(&smooth);
		CHECK_OK(exrio_write(goodt, &smooth, names3, &tiled, &err));
		img_free(&smooth);
	}
	size = file_size(good);
	CHECK(size > 1000);

	/* truncated: header cut, offsets cut, pixel data cut */
	static const double fracs[] = { 0.02, 0.5, 0.97 };
	for (int i = 0; i < 3; i++) {
		char name[64];
		snprintf(name, sizeof(name), "trunc-%d.exr", i);
		p = tpath(name);
		CHECK(copy_prefix(good, p, (size_t)((double)size * fracs[i])) == 0);
		CHECK(expect_fail(p, names3, 3, NULL) != 0);
		p = tpath(name);
		CHECK(copy_prefix(goodt, p, (size_t)((double)file_size(goodt) * fracs[i])) == 0);
		CHECK(expect_fail(p, names3, 3, NULL) != 0);
	}

	/* corrupt: 16 bytes flipped in the middle of the compressed pixel data */
	p = tpath("corrupt.exr");
	CHECK(copy_prefix(good, p, (size_t)size) == 0);
	{
		int fd = open(p, O_RDWR);
		unsigned char b[16];
		CHECK(fd >= 0 && pread(fd, b, 16, size / 2) == 16);
		for (int i = 0; i < 16; i++)
			b[i] ^= 0x5a;
		CHECK(pwrite(fd, b, 16, size / 2) == 16);
		close(fd);
	}
	CHECK(expect_fail(p, names3, 3, NULL) == -VT_ECORRUPT);
	p = tpath("corrupt-tiled.exr");
	CHECK(copy_prefix(goodt, p, (size_t)file_size(goodt)) == 0);
	{
		int fd = open(p, O_RDWR);
		unsigned char b[16];
		long at = file_size(goodt) / 2;
		CHECK(fd >= 0 && pread(fd, b, 16, at) == 16);
		for (int i = 0; i < 16; i++)
			b[i] = (unsigned char)~b[i];
		CHECK(pwrite(fd, b, 16, at) == 16);
		close(fd);
	}
	CHECK(expect_fail(p, names3, 3, NULL) == -VT_ECORRUPT);
	/*
	 * PIZ (wavelet + Huffman) has no checksum: corrupt data may decode to
	 * other values. It must still not crash or overrun (SAN build), and a
	 * failure must say which file.
	 */
	p = tpath("corrupt-piz.exr");
	CHECK_OK(exrio_write(p, &src, names3, &piz, &err));
	{
		long psize = file_size(p);
		int fd = open(p, O_RDWR);
		for (long at = psize / 3; fd >= 0 && at < psize - 64; at += psize / 7) {
			unsigned char b[8] = { 0xff, 0x00, 0xff, 0x13, 0x77, 0x00, 0x80, 0x7f };
			CHECK(pwrite(fd, b, 8, at) == 8);
		}
		if (fd >= 0)
			close(fd);
		struct vt_image img;
		int rc = exrio_read(p, names3, 3, &img, &err);
		CHECK(rc == 0 ? img.data != NULL : (img.data == NULL && strstr(err.msg, p) != NULL));
		img_free(&img);
	}

	/* absurd size: patch the dataWindow of a tiny file to 10^6 x 10^6 */
	p = tpath("huge.exr");
	{
		struct vt_image tiny;
		struct exrio_write_opts none = { false, 0, 0, true, EXRIO_NONE };
		static const char key[] = "dataWindow\0box2i";
		char buf[4096];
		FILE *f;
		size_t n;

		CHECK_OK(img_alloc(&tiny, 4, 4, 3, NULL));
		CHECK_OK(exrio_write(p, &tiny, names3, &none, &err));
		img_free(&tiny);
		f = fopen(p, "r+b");
		CHECK(f != NULL);
		n = f ? fread(buf, 1, sizeof(buf), f) : 0;
		char *at = memmem(buf, n, key, sizeof(key));
		CHECK(at != NULL);
		if (f && at) {
			int32_t box[4] = { 0, 0, 999999, 999999 }; /* little-endian host */
			fseek(f, (long)(at - buf) + (long)sizeof(key) + 4, SEEK_SET);
			fwrite(box, sizeof(box), 1, f);
		}
		if (f)
			fclose(f);
	}
	CHECK_OK(exrio_info(p, &info, &err));
	CHECK(info.width == 1000000 && info.height == 1000000);
	CHECK(expect_fail(p, names3, 3, "1000000x1000000") == -VT_EFORMAT);
	{
		struct vt_image reg;
		size_t chunks;
		int rc = exrio_read_region(p, names3, 3, 0, 500000, 4, 4, &reg, &chunks, &err);
		CHECK(rc != 0 && reg.data == NULL && strstr(err.msg, p) != NULL);
	}

	/* missing channel */
	static const char *const rgba[] = { "R", "G", "B", "A" };
	CHECK(expect_fail(good, rgba, 4, "channel \"A\" missing") == -VT_EMISSING);

	/* not an EXR file, empty file, no file */
	p = tpath("text.exr");
	{
		FILE *f = fopen(p, "w");
		fputs("this is not an image\n", f);
		fclose(f);
	}
	CHECK(expect_fail(p, names3, 3, "not an OpenEXR file") == -VT_EFORMAT);
	p = tpath("empty.exr");
	fclose(fopen(p, "w"));
	CHECK(expect_fail(p, names3, 3, "empty") == -VT_EFORMAT);
	CHECK(exrio_info(p, &info, &err) == -VT_EFORMAT && strstr(err.msg, p));
	p = tpath("absent.exr");
	CHECK(expect_fail(p, names3, 3, NULL) == -VT_EMISSING);

	/* a failed write leaves neither the file nor a temp */
	static const char *const dup[] = { "R", "R", "B" };
	p = tpath("dup.exr");
	CHECK(exrio_write(p, &src, dup, NULL, &err) == -EINVAL);
	CHECK(file_size(p) < 0);
	p = tpath("no-such-dir/x.exr");
	CHECK(exrio_write(p, &src, names3, NULL, &err) < 0 && strstr(err.msg, p));
	img_free(&src);
}

/*
 * NaN and infinities are refused on read (half and float, whole-image and
 * region reads, every layout), naming the file, the pixel in file
 * coordinates and the channel; finite values, negative and huge ones
 * included, pass bit for bit.
 */
static void test_non_finite_refused(void)
{
	static const struct {
		float v;
		const char *what;
	} bad[] = { { NAN, "is NaN" }, { INFINITY, "is +Inf" }, { -INFINITY, "is -Inf" } };
	static const char *const green[] = { "G" };
	struct exrio_write_opts lay[] = { { true, 16, 16, true, EXRIO_ZIP },
					  { false, 0, 0, false, EXRIO_PIZ },
					  { true, 8, 8, false, EXRIO_NONE } };
	struct vt_image src, back, reg;
	struct vt_err err = { "" };
	char want[600];

	CHECK_OK(img_alloc(&src, 37, 21, 3, NULL));
	fill_half_exact(&src); /* has negative values */
	img_px(&src, 3, 4)[1] = 60000.0f; /* finite, near the top of half */
	for (size_t l = 0; l < sizeof(lay) / sizeof(lay[0]); l++) {
		const char *p = tpath("finite.exr");
		CHECK_OK(exrio_write(p, &src, names3, &lay[l], &err));
		CHECK_OK(exrio_read(p, names3, 3, &back, &err));
		CHECK(same_bits(&src, &back));
		img_free(&back);
		for (size_t b = 0; b < sizeof(bad) / sizeof(bad[0]); b++) {
			struct vt_image poked;
			CHECK_OK(img_copy(&poked, &src, NULL));
			img_px(&poked, 29, 17)[2] = bad[b].v;
			img_px(&poked, 30, 18)[0] = bad[b].v; /* later: the first one is named */
			p = tpath("nonfinite.exr");
			CHECK_OK(exrio_write(p, &poked, names3, &lay[l], &err));
			err.msg[0] = 0;
			CHECK(exrio_read_rgb(p, &back, &err) == -VT_ERANGE);
			CHECK(back.data == NULL);
			snprintf(want, sizeof(want), "exr %s: pixel (29, 17) channel B %s", p,
				 bad[b].what);
			CHECK(strstr(err.msg, want) != NULL);
			if (l == 0 && b == 0)
				printf("  message: %s\n", err.msg);
			/* a region holding it names the same pixel in file coordinates */
			CHECK(exrio_read_region(p, names3, 3, 20, 10, 17, 11, &reg, NULL, &err) ==
			      -VT_ERANGE);
			CHECK(strstr(err.msg, want) != NULL);
			/* channels not asked for are not checked; regions without it read */
			CHECK_OK(exrio_read(p, green, 1, &back, &err));
			img_free(&back);
			CHECK_OK(exrio_read_region(p, names3, 3, 0, 0, 20, 10, &reg, NULL, &err));
			CHECK(is_crop(&src, &reg, 0, 0));
			img_free(&reg);
			img_free(&poked);
		}
	}
	img_free(&src);
}

static void test_write_is_atomic(void)
{
	struct vt_image a, b, back;
	struct vt_err err = { "" };
	const char *p = tpath("atomic.exr");
	char tmp[600];

	CHECK_OK(img_alloc(&a, 8, 8, 3, NULL));
	CHECK_OK(img_alloc(&b, 8, 8, 3, NULL));
	fill_float(&a);
	fill_half_exact(&b);
	CHECK_OK(exrio_write_rgb(p, &a, NULL, &err));
	CHECK_OK(exrio_write_rgb(p, &b, NULL, &err)); /* replaces */
	snprintf(tmp, sizeof(tmp), "%s.tmp", p);
	CHECK(file_size(tmp) < 0);
	CHECK_OK(exrio_read_rgb(p, &back, &err));
	CHECK(same_bits(&b, &back));
	img_free(&back);
	img_free(&a);
	img_free(&b);
}

/* Locate one probe; fetch them (tests/fetch-probes.sh) when absent. */
static int find_probe(char *path, size_t size, char *why, size_t why_size)
{
	const char *dir = getenv("VT_PROBE_DIR") ? getenv("VT_PROBE_DIR") : ".cache/probes";
	char log[600], cmd[1400];
	FILE *f;

	snprintf(path, size, "%s/city.exr", dir);
	if (file_size(path) > 0)
		return 0;
	if (file_size("tests/fetch-probes.sh") < 0) {
		snprintf(why, why_size, "no %s and no tests/fetch-probes.sh here (run from the "
			 "repository root)", path);
		return -1;
	}
	snprintf(log, sizeof(log), "%s/fetch-probes.log", tmpdir_);
	snprintf(cmd, sizeof(cmd), "sh tests/fetch-probes.sh >%s 2>&1", log);
	int rc = system(cmd);
	if (rc == 0 && file_size(path) > 0)
		return 0;
	/* the last line of the script's output says why */
	snprintf(why, why_size, "tests/fetch-probes.sh exited %d", rc);
	f = fopen(log, "r");
	if (f) {
		char line[200];
		while (fgets(line, sizeof(line), f)) {
			line[strcspn(line, "\n")] = 0;
			const char *u = strstr(line, "npm unreachable: ");
			if (line[0])
				snprintf(why, why_size, "%s", u ? u + 17 : line);
		}
		fclose(f);
	}
	return -1;
}

static void test_dwab_probe(void)
{
	char path[512], why[200];
	struct exrio_info info;
	struct vt_image img, reg;
	struct vt_err err = { "" };
	size_t chunks = 0;

	if (find_probe(path, sizeof(path), why, sizeof(why))) {
		if (strstr(why, "repository root"))
			SKIP("%s", why);
		else
			SKIP("npm unreachable: %s", why);
		return;
	}
	CHECK_OK(exrio_info(path, &info, &err));
	CHECK(info.compression == EXR_COMPRESSION_DWAB);
	CHECK(strcmp(exrio_compression_name(info.compression), "dwab") == 0);
	CHECK(!info.tiled);
	CHECK(info.width == 512 && info.height == 256);
	CHECK(info.n_channels == 3 && strcmp(info.channel[0], "B") == 0 &&
	      info.channel_type[0] == EXR_PIXEL_HALF);
	int rc = exrio_read_rgb(path, &img, &err);
	CHECK(rc == 0);
	if (rc) {
		printf("  %s\n", vt_err_msg(&err, rc));
		return;
	}
	CHECK(img.width == info.width && img.height == info.height && img.channels == 3);
	/*
	 * DWA is lossy (8x8 DCT): a few pixels next to bright sources ring
	 * slightly negative (city: 342 of 393216 values, min -0.077 vs max
	 * 11.05; OpenCV decodes the identical values). So: all finite, a
	 * tiny fraction negative and only by a little, genuinely HDR.
	 */
	double maxv = 0, minv = 0, sum = 0;
	size_t nonfinite = 0, negative = 0;
	for (size_t i = 0; i < img_count(&img); i++) {
		float v = img.data[i];
		if (!isfinite(v)) {
			nonfinite++;
			continue;
		}
		negative += v < 0;
		maxv = v > maxv ? v : maxv;
		minv = v < minv ? v : minv;
		sum += v;
	}
	CHECK(nonfinite == 0);
	CHECK(negative < img_count(&img) / 200);
	CHECK(minv > -0.02 * maxv);
	CHECK(maxv > 1.0); /* genuinely HDR */
	CHECK(sum / (double)img_count(&img) > 0.01);
	printf("  %s: %zux%zu %s, radiance max %.4g min %.4g mean %.4g, %zu negative\n", path,
	       img.width, img.height, exrio_compression_name(info.compression), maxv, minv,
	       sum / (double)img_count(&img), negative);
	CHECK_OK(exrio_read_region(path, names3, 3, 100, 40, 50, 30, &reg, &chunks, &err));
	CHECK(chunks == 1); /* DWAB: one 256-line block */
	CHECK(is_crop(&img, &reg, 100, 40));
	img_free(&reg);
	img_free(&img);
}

/* Sample files for tests/integration/exr_tools.sh. */
static int write_samples(const char *dir)
{
	static const struct {
		const char *name;
		size_t w, h, n;
		struct exrio_write_opts o;
	} s[] = {
		{ "scan_half_zip_rgb", 67, 45, 3, { false, 0, 0, true, EXRIO_ZIP } },
		{ "scan_float_none_y", 31, 17, 1, { false, 0, 0, false, EXRIO_NONE } },
		{ "scan_float_piz_rgb", 40, 33, 3, { false, 0, 0, false, EXRIO_PIZ } },
		{ "tiled_half_piz_rgb", 67, 45, 3, { true, 16, 16, true, EXRIO_PIZ } },
		{ "tiled_float_zip_rgba", 50, 37, 4, { true, 32, 16, false, EXRIO_ZIP } },
	};
	char path[1024], manifest[1024];
	struct vt_err err = { "" };
	FILE *m;

	snprintf(manifest, sizeof(manifest), "%s/manifest.txt", dir);
	m = fopen(manifest, "w");
	if (!m) {
		perror(manifest);
		return 1;
	}
	for (size_t i = 0; i < sizeof(s) / sizeof(s[0]); i++) {
		struct vt_image img;
		const char *const *names = names_for(s[i].n);
		FILE *f;
		int rc;

		if (img_alloc(&img, s[i].w, s[i].h, s[i].n, &err))
			return 1;
		if (s[i].o.half)
			fill_half_exact(&img);
		else
			fill_float(&img);
		snprintf(path, sizeof(path), "%s/%s.exr", dir, s[i].name);
		rc = exrio_write(path, &img, names, &s[i].o, &err);
		if (rc) {
			fprintf(stderr, "%s\n", vt_err_msg(&err, rc));
			return 1;
		}
		snprintf(path, sizeof(path), "%s/%s.f32", dir, s[i].name);
		f = fopen(path, "wb");
		if (!f || fwrite(img.data, sizeof(float), img_count(&img), f) != img_count(&img) ||
		    fclose(f))
			return 1;
		fprintf(m, "%s %zu %zu %zu", s[i].name, s[i].w, s[i].h, s[i].n);
		for (size_t k = 0; k < s[i].n; k++)
			fprintf(m, "%s%s", k ? "," : " ", names[k]);
		fprintf(m, "\n");
		img_free(&img);
	}
	return fclose(m) ? 1 : 0;
}

/* `--dump-rgb IN OUT`: R,G,B of IN as raw float32 (for the OpenCV cross-check). */
static int dump_rgb(const char *in, const char *out)
{
	struct vt_image img;
	struct vt_err err = { "" };
	int rc = exrio_read_rgb(in, &img, &err);
	FILE *f;

	if (rc) {
		fprintf(stderr, "%s\n", vt_err_msg(&err, rc));
		return 1;
	}
	f = fopen(out, "wb");
	rc = !f || fwrite(img.data, sizeof(float), img_count(&img), f) != img_count(&img);
	if (f && fclose(f))
		rc = 1;
	printf("%zu %zu 3\n", img.width, img.height);
	img_free(&img);
	return rc;
}

/* `--poke FILE X Y CHANNEL VALUE`: one sample of FILE set to VALUE, the layout kept. */
static int poke(char **argv)
{
	struct exrio_info info;
	struct exrio_write_opts o = { 0 };
	struct vt_image img = { 0 };
	struct vt_err err = { "" };
	const char *names[EXRIO_MAX_CHANNELS];
	unsigned long x = strtoul(argv[3], NULL, 10), y = strtoul(argv[4], NULL, 10);
	float v = strtof(argv[6], NULL);
	size_t c;
	int rc = exrio_info(argv[2], &info, &err);

	if (!rc)
		rc = exrio_read(argv[2], NULL, 0, &img, &err);
	if (rc) {
		fprintf(stderr, "%s\n", vt_err_msg(&err, rc));
		return 1;
	}
	for (size_t k = 0; k < info.n_channels; k++)
		names[k] = info.channel[k];
	for (c = 0; c < info.n_channels; c++)
		if (!strcmp(info.channel[c], argv[5]))
			break;
	if (c == info.n_channels || x >= img.width || y >= img.height) {
		fprintf(stderr, "poke: no channel %s or pixel (%lu, %lu) in %s\n", argv[5], x, y,
			argv[2]);
		img_free(&img);
		return 1;
	}
	img_px(&img, x, y)[c] = v;
	o.tiled = info.tiled;
	o.tile_w = info.tile_w;
	o.tile_h = info.tile_h;
	o.half = info.channel_type[c] == 1;
	o.compression = info.compression == EXR_COMPRESSION_PIZ	   ? EXRIO_PIZ
			: info.compression == EXR_COMPRESSION_NONE ? EXRIO_NONE
								   : EXRIO_ZIP;
	rc = exrio_write(argv[2], &img, names, &o, &err);
	img_free(&img);
	if (rc)
		fprintf(stderr, "%s\n", vt_err_msg(&err, rc));
	return rc ? 1 : 0;
}

/*
 * A small file whose header claims a huge data window is refused before any
 * image is allocated (before: a 200-byte file could ask for gigabytes).
 */
static void test_header_claims_too_much(void)
{
	struct exrio_write_opts zip = { false, 0, 0, false, EXRIO_ZIP };
	struct vt_image src;
	struct vt_err err = { "" };
	char p[512];
	unsigned char buf[4096];
	ssize_t got;
	int fd, at = -1;

	snprintf(p, sizeof(p), "%s", tpath("claims.exr"));
	CHECK_OK(img_alloc(&src, 4, 4, 3, NULL));
	fill_half_exact(&src);
	CHECK_OK(exrio_write(p, &src, names3, &zip, &err));
	img_free(&src);
	fd = open(p, O_RDWR);
	CHECK(fd >= 0);
	got = pread(fd, buf, sizeof(buf), 0);
	CHECK(got > 64);
	for (ssize_t i = 0; i + 32 < got; i++)
		if (!memcmp(buf + i, "dataWindow\0box2i\0", 17)) {
			at = (int)i + 17 + 4; /* after the name, type and size */
			break;
		}
	CHECK(at > 0);
	if (at > 0) {
		int32_t big = 15999; /* 16000^2 x 3 floats: 3 GiB, under the image cap */
		memcpy(buf + at + 8, &big, 4);  /* max.x */
		memcpy(buf + at + 12, &big, 4); /* max.y */
		CHECK(pwrite(fd, buf + at, 16, at) == 16);
	}
	close(fd);
	CHECK(expect_fail(p, names3, 3, "claims") != 0);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	if (argc == 3 && strcmp(argv[1], "--write-samples") == 0)
		return write_samples(argv[2]);
	if (argc == 4 && strcmp(argv[1], "--dump-rgb") == 0)
		return dump_rgb(argv[2], argv[3]);
	if (argc == 7 && strcmp(argv[1], "--poke") == 0)
		return poke(argv);
	tmpdir_ = check_tmpdir();
	RUN(test_roundtrip_matrix);
	RUN(test_read_all_channels_in_file_order);
	RUN(test_any_channel_names);
	RUN(test_uint_and_half_channels);
	RUN(test_core_compressions);
	RUN(test_region_reads);
	RUN(test_bad_input);
	RUN(test_header_claims_too_much);
	RUN(test_non_finite_refused);
	RUN(test_write_is_atomic);
	RUN(test_dwab_probe);
	return check_done();
}
