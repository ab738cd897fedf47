/*
 * Unit tests of lib/pngio: 16-bit linear round trips to 1/65535, previews
 * (exposure, clamping, sRGB encoding, NaN), reading 8/16-bit grey, grey+alpha,
 * RGB, RGBA and palette PNGs written independently with libpng (sRGB decoding
 * of colour, never of alpha), and clear errors without leaks on truncated,
 * corrupt, garbage, empty and non-PNG files (the SAN build runs these too).
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <png.h>
#include <stdint.h>
#include <sys/stat.h>

#include "lib/image.h"
#include "lib/pngio.h"

static const char *tmpdir_;

static const char *tpath(const char *name)
{
	static char buf[16][512];
	static int i;

	i = (i + 1) % 16;
	snprintf(buf[i], sizeof(buf[i]), "%s/%s", tmpdir_, name);
	return buf[i];
}

static double srgb_to_linear(double v)
{
	return v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4);
}

static double linear_to_srgb(double v)
{
	return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}

static void test_write16_roundtrip(void)
{
	static const size_t nch[] = { 1, 2, 3, 4 };
	struct vt_err err = { "" };

	for (size_t t = 0; t < 4; t++) {
		struct vt_image src, back;
		const char *p = tpath("rt16.png");
		size_t n = nch[t];
		double worst = 0;

		CHECK_OK(img_alloc(&src, 37, 23, n, NULL));
		for (size_t i = 0; i < img_count(&src); i++)
			src.data[i] = (float)fmod(i * 0.6180339887, 1.0);
		src.data[0] = 0.0f;
		src.data[1] = 1.0f;
		CHECK_OK(pngio_write16(p, &src, &err));
		CHECK_OK(pngio_read(p, true, &back, &err));
		CHECK(back.width == 37 && back.height == 23 && back.channels == n);
		if (back.data && back.channels == n)
			for (size_t i = 0; i < img_count(&src); i++) {
				double d = fabs((double)back.data[i] - src.data[i]);
				worst = d > worst ? d : worst;
			}
		CHECK(worst <= 0.5 / 65535 + 1e-7); /* rounding to the nearest 1/65535 */
		CHECK(back.data && back.data[0] == 0.0f && back.data[1] == 1.0f);
		/* values on the 1/65535 grid come back exactly */
		for (size_t i = 0; i < img_count(&src); i++)
			src.data[i] = (float)((i * 4099) % 65536) / 65535.0f;
		img_free(&back);
		CHECK_OK(pngio_write16(p, &src, &err));
		CHECK_OK(pngio_read(p, true, &back, &err));
		if (back.data)
			for (size_t i = 0; i < img_count(&src); i++)
				CHECK(fabsf(back.data[i] - src.data[i]) < 1e-7f);
		img_free(&back);
		img_free(&src);
	}
}

static void test_write16_clamps(void)
{
	struct vt_image src, back;
	struct vt_err err = { "" };
	const char *p = tpath("clamp16.png");

	CHECK_OK(img_alloc(&src, 4, 1, 1, NULL));
	src.data[0] = -3.0f;
	src.data[1] = 7.5f;
	src.data[2] = NAN;
	src.data[3] = INFINITY;
	CHECK_OK(pngio_write16(p, &src, &err));
	CHECK_OK(pngio_read(p, true, &back, &err));
	CHECK(back.data && back.data[0] == 0.0f && back.data[1] == 1.0f &&
	      back.data[2] == 0.0f && back.data[3] == 1.0f);
	img_free(&back);
	img_free(&src);
	CHECK_OK(img_alloc(&src, 2, 2, 5, NULL));
	CHECK(pngio_write16(p, &src, &err) == -VT_ERANGE);
	img_free(&src);
}

static void test_preview(void)
{
	static const float vals[] = { 0.0f, 0.001f, 0.05f, 0.18f, 0.25f, 0.5f, 2.0f, -1.0f };
	struct vt_image src, enc, lin;
	struct vt_err err = { "" };
	const char *p = tpath("preview.png");
	const double stops = 2.0;

	CHECK_OK(img_alloc(&src, 8, 2, 3, NULL));
	for (size_t x = 0; x < 8; x++)
		for (int c = 0; c < 3; c++) {
			img_px(&src, x, 0)[c] = vals[x] * (float)(c + 1) / 3.0f;
			img_px(&src, x, 1)[c] = NAN;
		}
	CHECK_OK(pngio_write_preview(p, &src, stops, &err));
	CHECK_OK(pngio_read(p, true, &enc, &err)); /* the stored sRGB codes / 255 */
	CHECK_OK(pngio_read(p, false, &lin, &err)); /* decoded to linear */
	CHECK(enc.channels == 3 && enc.width == 8 && enc.height == 2);
	if (enc.data && lin.data) {
		for (size_t x = 0; x < 8; x++)
			for (int c = 0; c < 3; c++) {
				double v = img_px(&src, x, 0)[c] * 4.0; /* 2 stops */
				v = v < 0 ? 0 : v > 1 ? 1 : v;
				double code = round(255.0 * linear_to_srgb(v));
				CHECK_NEAR(img_px(&enc, x, 0)[c] * 255.0, code, 1e-4);
				CHECK_NEAR(img_px(&lin, x, 0)[c], srgb_to_linear(code / 255.0), 1e-6);
				/* and within 8-bit sRGB quantisation of the exposed value */
				CHECK_NEAR(img_px(&lin, x, 0)[c], v, 0.01 * v + 0.0005);
				CHECK(img_px(&enc, x, 1)[c] == 0.0f); /* NaN shows black */
			}
		CHECK(img_px(&enc, 4, 0)[2] == 1.0f); /* 0.25 * 2^2 = 1: white */
		CHECK(img_px(&enc, 6, 0)[0] == 1.0f); /* clamped */
	}
	img_free(&enc);
	img_free(&lin);
	img_free(&src);

	/* one channel: grey RGB */
	CHECK_OK(img_alloc(&src, 3, 1, 1, NULL));
	src.data[0] = 0.1f;
	src.data[1] = 0.5f;
	src.data[2] = 0.9f;
	CHECK_OK(pngio_write_preview(p, &src, 0.0, &err));
	CHECK_OK(pngio_read(p, false, &lin, &err));
	CHECK(lin.channels == 3);
	if (lin.data)
		for (size_t x = 0; x < 3; x++) {
			CHECK(img_px(&lin, x, 0)[0] == img_px(&lin, x, 0)[1]);
			CHECK(img_px(&lin, x, 0)[1] == img_px(&lin, x, 0)[2]);
			CHECK_NEAR(img_px(&lin, x, 0)[0], src.data[x], 0.01 * src.data[x]);
		}
	img_free(&lin);
	img_free(&src);
}

/* An independent PNG via libpng's simplified API (rows of raw samples). */
static int write_raw_png(const char *path, int w, int h, int ctype, int depth,
			 const unsigned char *data, const png_color *palette, int npal)
{
	FILE *f = fopen(path, "wb");
	png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
	png_infop info = png ? png_create_info_struct(png) : NULL;
	int ch = ctype == PNG_COLOR_TYPE_GRAY ? 1 : ctype == PNG_COLOR_TYPE_GRAY_ALPHA ? 2
		 : ctype == PNG_COLOR_TYPE_RGB ? 3 : ctype == PNG_COLOR_TYPE_RGB_ALPHA ? 4 : 1;
	size_t rowbytes = (size_t)w * ch * (depth == 16 ? 2 : 1);

	if (!f || !png || !info || setjmp(png_jmpbuf(png))) {
		if (png)
			png_destroy_write_struct(&png, &info);
		if (f)
			fclose(f);
		return -1;
	}
	png_init_io(png, f);
	png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, depth, ctype, PNG_INTERLACE_ADAM7,
		     PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
	if (palette)
		png_set_PLTE(png, info, palette, npal);
	png_write_info(png, info);
	for (int pass = png_set_interlace_handling(png); pass > 0; pass--)
		for (int y = 0; y < h; y++)
			png_write_row(png, data + (size_t)y * rowbytes);
	png_write_end(png, info);
	png_destroy_write_struct(&png, &info);
	return fclose(f) ? -1 : 0;
}

static void test_read_formats(void)
{
	struct vt_image img;
	struct vt_err err = { "" };
	const char *p;

	/* 8-bit grey */
	static const unsigned char g8[] = { 0, 128, 255, 64 };
	p = tpath("g8.png");
	CHECK(write_raw_png(p, 2, 2, PNG_COLOR_TYPE_GRAY, 8, g8, NULL, 0) == 0);
	CHECK_OK(pngio_read(p, true, &img, &err));
	CHECK(img.channels == 1 && img.width == 2 && img.height == 2);
	if (img.data) {
		CHECK_NEAR(img.data[1], 128.0 / 255.0, 1e-7);
		CHECK_NEAR(img.data[3], 64.0 / 255.0, 1e-7);
	}
	img_free(&img);
	CHECK_OK(pngio_read(p, false, &img, &err));
	if (img.data) {
		CHECK_NEAR(img.data[1], srgb_to_linear(128.0 / 255.0), 1e-6);
		CHECK(img.data[0] == 0.0f && img.data[2] == 1.0f);
	}
	img_free(&img);

	/* 16-bit grey + alpha, big-endian samples */
	static const unsigned char ga16[] = { 0x80, 0x00, 0x40, 0x00, 0xff, 0xff, 0x00, 0x01 };
	p = tpath("ga16.png");
	CHECK(write_raw_png(p, 2, 1, PNG_COLOR_TYPE_GRAY_ALPHA, 16, ga16, NULL, 0) == 0);
	CHECK_OK(pngio_read(p, false, &img, &err));
	CHECK(img.channels == 2);
	if (img.data) {
		CHECK_NEAR(img.data[0], srgb_to_linear(32768.0 / 65535.0), 1e-6);
		CHECK_NEAR(img.data[1], 16384.0 / 65535.0, 1e-7); /* alpha: not decoded */
		CHECK(img.data[2] == 1.0f);
		CHECK_NEAR(img.data[3], 1.0 / 65535.0, 1e-9);
	}
	img_free(&img);

	/* 8-bit RGBA: alpha stays linear */
	static const unsigned char rgba8[] = { 255, 0, 128, 128, 10, 20, 30, 255 };
	p = tpath("rgba8.png");
	CHECK(write_raw_png(p, 2, 1, PNG_COLOR_TYPE_RGB_ALPHA, 8, rgba8, NULL, 0) == 0);
	CHECK_OK(pngio_read(p, false, &img, &err));
	CHECK(img.channels == 4);
	if (img.data) {
		CHECK(img.data[0] == 1.0f && img.data[1] == 0.0f);
		CHECK_NEAR(img.data[2], srgb_to_linear(128.0 / 255.0), 1e-6);
		CHECK_NEAR(img.data[3], 128.0 / 255.0, 1e-7);
		CHECK_NEAR(img.data[6], srgb_to_linear(30.0 / 255.0), 1e-6);
	}
	img_free(&img);

	/* 16-bit RGB, linear */
	static const unsigned char rgb16[] = { 0x12, 0x34, 0xab, 0xcd, 0xff, 0xfe };
	p = tpath("rgb16.png");
	CHECK(write_raw_png(p, 1, 1, PNG_COLOR_TYPE_RGB, 16, rgb16, NULL, 0) == 0);
	CHECK_OK(pngio_read(p, true, &img, &err));
	CHECK(img.channels == 3);
	if (img.data) {
		CHECK_NEAR(img.data[0], 0x1234 / 65535.0, 1e-7);
		CHECK_NEAR(img.data[1], 0xabcd / 65535.0, 1e-7);
		CHECK_NEAR(img.data[2], 0xfffe / 65535.0, 1e-7);
	}
	img_free(&img);

	/* palette: expanded to RGB */
	static const png_color pal[] = { { 0, 0, 0 }, { 255, 128, 0 } };
	static const unsigned char idx[] = { 1, 0, 0, 1 };
	p = tpath("pal.png");
	CHECK(write_raw_png(p, 4, 1, PNG_COLOR_TYPE_PALETTE, 8, idx, pal, 2) == 0);
	CHECK_OK(pngio_read(p, true, &img, &err));
	CHECK(img.channels == 3 && img.width == 4);
	if (img.data) {
		CHECK(img.data[0] == 1.0f && img.data[2] == 0.0f && img.data[3] == 0.0f);
		CHECK_NEAR(img.data[1], 128.0 / 255.0, 1e-7);
		CHECK(img.data[9] == 1.0f);
	}
	img_free(&img);
}

static long file_size(const char *p)
{
	struct stat st;

	return stat(p, &st) == 0 ? (long)st.st_size : -1;
}

static int copy_prefix(const char *from, const char *to, long len)
{
	FILE *f = fopen(from, "rb"), *g = fopen(to, "wb");
	char buf[4096];
	size_t n;
	int rc = f && g ? 0 : -1;

	while (!rc && len > 0 &&
	       (n = fread(buf, 1, len < (long)sizeof(buf) ? (size_t)len : sizeof(buf), f)) > 0) {
		fwrite(buf, 1, n, g);
		len -= (long)n;
	}
	if (f)
		fclose(f);
	if (g && fclose(g))
		rc = -1;
	return rc;
}

static int expect_fail(const char *p, const char *needle)
{
	struct vt_image img;
	struct vt_err err = { "" };
	int rc = pngio_read(p, false, &img, &err);

	if (rc == 0 || img.data != NULL || !strstr(err.msg, p) ||
	    (needle && !strstr(err.msg, needle))) {
		printf("  %s: rc %d msg \"%s\" (wanted a failure mentioning \"%s\")\n", p, rc,
		       err.msg, needle ? needle : "");
		img_free(&img);
		return 0;
	}
	printf("  as expected: %s\n", err.msg);
	return rc;
}

static void test_bad_png(void)
{
	struct vt_image src;
	struct vt_err err = { "" };
	char good[512];
	const char *p;
	long size;

	snprintf(good, sizeof(good), "%s", tpath("good.png"));
	CHECK_OK(img_alloc(&src, 64, 48, 3, NULL));
	for (size_t i = 0; i < img_count(&src); i++)
		src.data[i] = (float)fmod(i * 0.377, 1.0);
	CHECK_OK(pngio_write16(good, &src, &err));
	img_free(&src);
	size = file_size(good);
	CHECK(size > 1000);

	/* truncated: inside IHDR, inside IDAT, just before IEND */
	static const long cuts[] = { 20, 0, -8 };
	for (int i = 0; i < 3; i++) {
		long len = cuts[i] > 0 ? cuts[i] : cuts[i] == 0 ? size / 2 : size + cuts[i];
		p = tpath("trunc.png");
		CHECK(copy_prefix(good, p, len) == 0);
		CHECK(expect_fail(p, NULL) != 0);
	}

	/* corrupt: bytes flipped inside the image data (CRC and zlib) */
	p = tpath("corrupt.png");
	CHECK(copy_prefix(good, p, size) == 0);
	{
		int fd = open(p, O_RDWR);
		unsigned char b[8];
		CHECK(fd >= 0 && pread(fd, b, 8, size / 2) == 8);
		for (int i = 0; i < 8; i++)
			b[i] ^= 0xa5;
		CHECK(pwrite(fd, b, 8, size / 2) == 8);
		close(fd);
	}
	CHECK(expect_fail(p, NULL) == -VT_ECORRUPT);

	/* garbage after a valid signature */
	p = tpath("garbage.png");
	{
		FILE *f = fopen(p, "wb");
		static const unsigned char sig[8] = { 0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n' };
		fwrite(sig, 1, 8, f);
		for (int i = 0; i < 500; i++)
			fputc((i * 37 + 11) & 0xff, f);
		fclose(f);
	}
	CHECK(expect_fail(p, NULL) == -VT_ECORRUPT);

	p = tpath("text.png");
	{
		FILE *f = fopen(p, "w");
		fputs("definitely not a png\n", f);
		fclose(f);
	}
	CHECK(expect_fail(p, "not a PNG") == -VT_EFORMAT);
	p = tpath("empty.png");
	fclose(fopen(p, "w"));
	CHECK(expect_fail(p, "empty") == -VT_EFORMAT);
	p = tpath("absent.png");
	CHECK(expect_fail(p, NULL) == -VT_EMISSING);

	/* writes into a missing folder fail cleanly */
	CHECK_OK(img_alloc(&src, 2, 2, 3, NULL));
	p = tpath("no-such-dir/x.png");
	CHECK(pngio_write16(p, &src, &err) < 0 && strstr(err.msg, p) != NULL);
	CHECK(pngio_write_preview(p, &src, 0, &err) < 0 && strstr(err.msg, p) != NULL);
	img_free(&src);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	tmpdir_ = check_tmpdir();
	RUN(test_write16_roundtrip);
	RUN(test_write16_clamps);
	RUN(test_preview);
	RUN(test_read_formats);
	RUN(test_bad_png);
	return check_done();
}
