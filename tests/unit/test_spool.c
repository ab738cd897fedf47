/*
 * Unit tests of daemon/spool's capture files: R, G, B and the HDR merge's
 * "flags" channel in one tiled half EXR; RGB readers unaffected; a bracket
 * saturated (or dark) in every exposure flagged as such.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "daemon/spool.h"
#include "lib/exrio.h"
#include "lib/rig.h"
#include "tests/unit/check.h"
#include "workers/hdr.h"

static void test_capture_flags_channel(void)
{
	struct rig rig;
	struct vt_err err = {{0}};
	struct vt_image dn[2] = {{0}}, rad = {0}, flags = {0}, back = {0}, f = {0};
	struct hdr_exposure ex[2];
	const char *dir = check_tmpdir();
	static const char *const fl[1] = {"flags"};
	char path[512];
	uint64_t bytes = 0;

	CHECK_OK(rig_load("etc/rig-sim.json", &rig, &err));
	struct rig_camera cam = rig.cam[0];
	CHECK_OK(rig_camera_resize(&cam, 16, 12, &err));
	double max = ldexp(1.0, cam.bits) - 1;
	for (int k = 0; k < 2; k++) {
		CHECK_OK(img_alloc(&dn[k], 16, 12, 3, &err));
		ex[k].dn = &dn[k];
		ex[k].exposure_ms = k ? 8 : 2;
		ex[k].gain = 1;
	}
	for (size_t i = 0; i < 16 * 12; i++)
		for (int c = 0; c < 3; c++) {
			/* column 0: saturated in both; column 1: black in both; else well exposed */
			size_t x = i % 16;
			dn[0].data[3 * i + c] = x == 0 ? (float)max : x == 1 ? 0.0f : (float)(max * 0.1);
			dn[1].data[3 * i + c] = x == 0 ? (float)max : x == 1 ? 0.0f : (float)(max * 0.4);
		}
	CHECK_OK(hdr_merge(&cam, ex, 2, NULL, &rad, &flags, &err));
	snprintf(path, sizeof(path), "%s/sweep-h-000.exr", dir);
	CHECK_OK(spool_write_capture(path, &rad, &flags, 64, &bytes, &err));
	CHECK(bytes > 0);

	struct exrio_info info;
	CHECK_OK(exrio_info(path, &info, &err));
	CHECK(info.tiled && info.n_channels == 4);
	bool have_flags = false;
	for (size_t c = 0; c < info.n_channels; c++) {
		CHECK(info.channel_type[c] == 1); /* half */
		have_flags |= !strcmp(info.channel[c], "flags");
	}
	CHECK(have_flags);
	/* RGB readers see the radiance, within half precision */
	CHECK_OK(exrio_read_rgb(path, &back, &err));
	CHECK(back.channels == 3 && back.width == 16 && back.height == 12);
	double worst = 0;
	for (size_t i = 0; i < img_count(&rad); i++) {
		double d = fabs(back.data[i] - rad.data[i]) / (fabs(rad.data[i]) + 1e-4);
		if (d > worst && d > 1e-3)
			printf("  %zu: %g vs %g\n", i, rad.data[i], back.data[i]);
		if (d > worst)
			worst = d;
	}
	if (worst >= 1e-3)
		printf("  worst relative difference %g\n", worst);
	CHECK(worst < 1e-3);
	/* the flags: exact, saturated / dark where every exposure was */
	CHECK_OK(exrio_read(path, fl, 1, &f, &err));
	CHECK(f.channels == 1);
	for (size_t i = 0; i < 16 * 12; i++) {
		size_t x = i % 16;
		int want = x == 0 ? HDR_SATURATED : x == 1 ? HDR_DARK : HDR_OK;
		if ((int)f.data[i] != want || f.data[i] != flags.data[i]) {
			CHECK((int)f.data[i] == want);
			break;
		}
	}
	/* mismatched flags are refused, naming the file */
	struct vt_image bad = {0};
	CHECK_OK(img_alloc(&bad, 4, 4, 1, &err));
	CHECK(spool_write_capture(path, &rad, &bad, 64, NULL, &err) < 0);
	CHECK(strstr(err.msg, "sweep-h-000.exr") != NULL);
	img_free(&bad);
	for (int k = 0; k < 2; k++)
		img_free(&dn[k]);
	img_free(&rad);
	img_free(&flags);
	img_free(&back);
	img_free(&f);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_capture_flags_channel);
	return check_done();
}
