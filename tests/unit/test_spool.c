/*
 * Unit tests of daemon/spool's capture files: R, G, B and the HDR merge's
 * "flags" channel in one tiled half EXR; RGB readers unaffected; a bracket
 * saturated (or dark) in every exposure flagged as such.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "daemon/spool.h"
#include "lib/atomic_file.h"
#include "lib/exrio.h"
#include "lib/rig.h"
#include "tests/unit/check.h"
#include "workers/hdr.h"

static void test_capture_flags_channel(void)
{
	struct rig rig;
	struct vt_err err = {{0}};
	struct vt_image dn[2] = {{0}}, rad = {0}, flags = {0}, var = {0}, back = {0}, f = {0};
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
	CHECK_OK(hdr_merge_var(&cam, ex, 2, NULL, &rad, &var, &flags, &err));
	snprintf(path, sizeof(path), "%s/sweep-h-000.exr", dir);
	CHECK_OK(spool_write_capture(path, &rad, &var, &flags, 64, &bytes, &err));
	CHECK(bytes > 0);

	struct exrio_info info;
	CHECK_OK(exrio_info(path, &info, &err));
	CHECK(info.tiled && info.n_channels == 7);
	bool have_flags = false;
	int n_var = 0;
	for (size_t c = 0; c < info.n_channels; c++) {
		bool v = !strncmp(info.channel[c], "variance.", 9);
		CHECK(info.channel_type[c] == (v ? 2 : 1)); /* variance float, the rest half */
		have_flags |= !strcmp(info.channel[c], "flags");
		n_var += v;
	}
	CHECK(have_flags && n_var == 3);
	/* the variance reads back exactly (float), small as it is */
	static const char *const vn[3] = { "variance.R", "variance.G", "variance.B" };
	struct vt_image vb = {0};
	CHECK_OK(exrio_read(path, vn, 3, &vb, &err));
	for (size_t i = 0; i < img_count(&var); i++)
		if (vb.data[i] != var.data[i]) {
			CHECK(vb.data[i] == var.data[i]);
			break;
		}
	CHECK(var.data[3 * 2] > 0 && var.data[3 * 2] < 1e-3);
	img_free(&vb);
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
	CHECK(spool_write_capture(path, &rad, NULL, &bad, 64, NULL, &err) < 0);
	CHECK(strstr(err.msg, "sweep-h-000.exr") != NULL);
	CHECK(spool_write_capture(path, &rad, &bad, &flags, 64, NULL, &err) < 0);
	CHECK(strstr(err.msg, "sweep-h-000.exr") != NULL);
	img_free(&bad);
	for (int k = 0; k < 2; k++)
		img_free(&dn[k]);
	img_free(&rad);
	img_free(&var);
	img_free(&flags);
	img_free(&back);
	img_free(&f);
}

/*
 * spool_access: the modes of what is created under the root (issue 17: every
 * local user could read every scan), and the root's group inherited.
 */
static void test_prepare_root_modes(void)
{
	static const struct {
		const char *access;
		mode_t dir, file;
	} cases[] = {{"private", 0700, 0600}, {"group", 0750, 0640}, {"world", 0755, 0644}};
	mode_t saved = umask(022);
	struct vt_err err;

	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		char root[512], sub[600], file[700];
		struct stat st;
		snprintf(root, sizeof(root), "%s/spool-%s", check_tmpdir(), cases[i].access);
		CHECK_OK(spool_prepare_root(root, cases[i].access, "", &err));
		snprintf(sub, sizeof(sub), "%s/scan/captures", root);
		CHECK_OK(af_mkdirs(sub, &err));
		snprintf(file, sizeof(file), "%s/plan.json", sub);
		CHECK_OK(af_write(file, "{}", 2, &err));
		CHECK(stat(sub, &st) == 0 && (st.st_mode & 0777) == cases[i].dir);
		CHECK(stat(file, &st) == 0 && (st.st_mode & 0777) == cases[i].file);
		CHECK(stat(root, &st) == 0 &&
		      !!(st.st_mode & S_ISGID) == (strcmp(cases[i].access, "private") != 0));
	}
	{
		char root[512];
		snprintf(root, sizeof(root), "%s/spool-bad", check_tmpdir());
		CHECK(spool_prepare_root(root, "everyone", "", &err) == -VT_ECONFIG);
		CHECK(spool_prepare_root(root, "group", "no-such-group-vt", &err) == -VT_ECONFIG);
		CHECK(strstr(err.msg, "no-such-group-vt") != NULL);
		char gid[32];
		snprintf(gid, sizeof(gid), "%d", (int)getgid()); /* a gid, which we may always give */
		CHECK_OK(spool_prepare_root(root, "group", gid, &err));
	}
	umask(saved);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_capture_flags_channel);
	RUN(test_prepare_root_modes);
	return check_done();
}
