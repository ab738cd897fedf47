/*
 * fuzz_capture_set — captures.json (lib/capture_set.h).
 *
 * The bytes become captures.json in a fresh folder, and every image it names
 * (found by a first look with jansson, plain names only) is created empty, so
 * cs_load gets past its existence checks to the rest of the validation. A set
 * that loads has a camera of 1..16384 pixels a side, 1..2 monitors, image
 * entries with safe, distinct file names (no "..", not absolute) of known
 * kinds and monitors, sweeps with a positive sigma and unit direction,
 * backdrops with a reference, and cs_select partitions the images by kind.
 * A set that does not load says why.
 */
#include "tests/fuzz/fuzz.h"

#include <dirent.h>
#include <math.h>

#include <jansson.h>

#include "lib/capture_set.h"
#include "lib/rig.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static char set_dir[512];

static void clear_dir(void)
{
	DIR *d = opendir(set_dir);
	struct dirent *e;
	char p[1024];

	if (!d)
		return;
	while ((e = readdir(d)) != NULL) {
		if (e->d_name[0] == '.' && (!e->d_name[1] || (e->d_name[1] == '.' && !e->d_name[2])))
			continue;
		snprintf(p, sizeof(p), "%s/%s", set_dir, e->d_name);
		unlink(p);
	}
	closedir(d);
}

static void touch(const char *name)
{
	char p[1024];
	int fd;

	if (!name || !*name || strchr(name, '/') || strlen(name) > 200 || !strcmp(name, ".") ||
	    !strcmp(name, ".."))
		return;
	snprintf(p, sizeof(p), "%s/%s", set_dir, name);
	fd = open(p, O_WRONLY | O_CREAT | O_CLOEXEC, 0600);
	if (fd >= 0)
		close(fd);
}

static void touch_listed(const uint8_t *data, size_t size)
{
	json_t *doc = json_loadb((const char *)data, size, 0, NULL);
	json_t *imgs = json_object_get(doc, "images"), *im;
	size_t i;

	json_array_foreach(imgs, i, im)
	{
		if (i >= 256)
			break;
		touch(json_string_value(json_object_get(im, "file")));
		touch(json_string_value(json_object_get(im, "reference")));
	}
	json_decref(doc);
}

static void check_set(const struct capture_set *cs)
{
	size_t total = 0, *idx = NULL;

	FUZZ_CHECK(cs->width >= 1 && cs->width <= 16384 && cs->height >= 1 && cs->height <= 16384,
		   "camera %zux%zu", cs->width, cs->height);
	FUZZ_CHECK(FUZZ_STR_OK(cs->serial) && FUZZ_STR_OK(cs->dir), "strings");
	FUZZ_CHECK(cs->n_monitors <= 2, "%zu monitors", cs->n_monitors);
	FUZZ_CHECK(isfinite(cs->turntable_deg), "turntable_deg");
	FUZZ_CHECK(cs->n_images <= cs->cap_images && (cs->image || !cs->n_images), "images");
	for (size_t i = 0; i < cs->n_images; i++) {
		const struct cs_image *im = &cs->image[i];
		FUZZ_CHECK(FUZZ_STR_OK(im->file) && im->file[0] && im->file[0] != '/' &&
				   !strstr(im->file, ".."),
			   "image %zu file \"%.60s\"", i, im->file);
		FUZZ_CHECK(im->kind >= CS_SWEEP && im->kind <= CS_LIGHT, "image %zu kind %d", i,
			   (int)im->kind);
		FUZZ_CHECK(im->monitor == RIG_BACK || im->monitor == RIG_BOTTOM ||
				   im->monitor == CS_MONITOR_ALL,
			   "image %zu monitor %d", i, im->monitor);
		for (size_t j = 0; j < i; j++)
			FUZZ_CHECK(strcmp(im->file, cs->image[j].file), "file \"%s\" listed twice",
				   im->file);
		if (im->kind == CS_SWEEP)
			FUZZ_CHECK(im->pat.sigma_px > 0 && isfinite(im->pat.offset_px) &&
					   fabs(hypot(im->pat.dir[0], im->pat.dir[1]) - 1) < 1e-6,
				   "sweep %zu: sigma %g dir (%g, %g)", i, im->pat.sigma_px,
				   im->pat.dir[0], im->pat.dir[1]);
		if (im->kind == CS_BACKDROP)
			FUZZ_CHECK(FUZZ_STR_OK(im->reference) && im->reference[0] &&
					   im->pat.wavelength_px > 0,
				   "backdrop %zu", i);
		if (im->kind == CS_LIGHT)
			FUZZ_CHECK(im->light >= 0 && isfinite(im->rotation_deg), "light %zu", i);
	}
	for (int k = CS_SWEEP; k <= CS_LIGHT; k++) {
		size_t n = cs_select(cs, (enum cs_kind)k, &idx);
		for (size_t j = 0; j < n; j++)
			FUZZ_CHECK(idx[j] < cs->n_images && cs->image[idx[j]].kind == (enum cs_kind)k &&
					   (j == 0 || idx[j] > idx[j - 1]),
				   "cs_select");
		total += n;
		free(idx);
		idx = NULL;
	}
	FUZZ_CHECK(total == cs->n_images, "cs_select covers %zu of %zu", total, cs->n_images);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct capture_set cs;
	struct vt_err err = { { 0 } };
	char path[1024];
	int rc;

	if (size > (1u << 18))
		return 0;
	if (!set_dir[0]) {
		snprintf(set_dir, sizeof(set_dir), "%s/set", fuzz_dir());
		mkdir(set_dir, 0700);
	}
	clear_dir();
	snprintf(path, sizeof(path), "%s/captures.json", set_dir);
	touch_listed(data, size);
	{
		int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
		if (fd < 0 || write(fd, data, size) != (ssize_t)size)
			abort();
		close(fd);
	}
	memset(&cs, 0, sizeof(cs));
	rc = cs_load(set_dir, &cs, &err);
	if (rc == 0)
		check_set(&cs);
	else
		FUZZ_CHECK_ERR(rc, &err);
	cs_free(&cs);
	return 0;
}
