/*
 * powercut_restore STATE: the tree a disk holds after the cut traced in
 * STATE (tests/powercut/powercut.h): in every traced folder, each regular
 * file whose name is not in the folder's durable listing is removed, and
 * each listed name gets its file's durable content. Prints what it did;
 * exit 0, or 1 with a message if the state is unusable.
 */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

struct entry {
	char name[NAME_MAX + 1];
	unsigned long id;
};

static int copy_file(const char *from, const char *to)
{
	char tmp[PATH_MAX + 16], buf[65536];
	int in = open(from, O_RDONLY | O_CLOEXEC), out;
	ssize_t n;

	if (in < 0)
		return -1;
	snprintf(tmp, sizeof(tmp), "%s.pcrestore", to);
	out = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0640);
	if (out < 0) {
		close(in);
		return -1;
	}
	while ((n = read(in, buf, sizeof(buf))) > 0)
		if (write(out, buf, (size_t)n) != n) {
			n = -1;
			break;
		}
	close(in);
	close(out);
	if (n < 0 || rename(tmp, to) < 0) {
		unlink(tmp);
		return -1;
	}
	return 0;
}

/* Make one folder what its durable listing says; counts into *removed, *restored. */
static int restore_dir(const char *state, const char *listing, unsigned *removed,
		       unsigned *restored)
{
	FILE *f = fopen(listing, "r");
	char dir[PATH_MAX], line[PATH_MAX + 64], p[PATH_MAX * 2], src[PATH_MAX + 64];
	struct entry *e = NULL;
	size_t n = 0, cap = 0;
	struct dirent *de;
	DIR *d;

	if (!f || !fgets(dir, sizeof(dir), f)) {
		fprintf(stderr, "powercut_restore: %s: unreadable listing\n", listing);
		if (f)
			fclose(f);
		return -1;
	}
	dir[strcspn(dir, "\n")] = 0;
	while (fgets(line, sizeof(line), f)) {
		char *sp = strrchr(line, ' ');
		if (!sp)
			continue;
		*sp = 0;
		if (n == cap) {
			cap = cap ? 2 * cap : 64;
			e = realloc(e, cap * sizeof(*e));
			if (!e) {
				fclose(f);
				return -1;
			}
		}
		snprintf(e[n].name, sizeof(e[n].name), "%s", line);
		e[n].id = strtoul(sp + 1, NULL, 10);
		n++;
	}
	fclose(f);
	if ((d = opendir(dir)) != NULL) {
		while ((de = readdir(d)) != NULL) {
			struct stat st;
			size_t k;
			snprintf(p, sizeof(p), "%s/%s", dir, de->d_name);
			if (lstat(p, &st) || !S_ISREG(st.st_mode))
				continue;
			for (k = 0; k < n && strcmp(e[k].name, de->d_name); k++)
				;
			if (k == n && unlink(p) == 0) {
				printf("  lost %s\n", p);
				++*removed;
			}
		}
		closedir(d);
	}
	for (size_t k = 0; k < n; k++) {
		snprintf(p, sizeof(p), "%s/%s", dir, e[k].name);
		snprintf(src, sizeof(src), "%s/files/%lu", state, e[k].id);
		if (copy_file(src, p)) {
			fprintf(stderr, "powercut_restore: %s: no durable content (%s): %s\n", p, src,
				strerror(errno));
			free(e);
			return -1;
		}
		++*restored;
	}
	free(e);
	return 0;
}

int main(int argc, char **argv)
{
	char dirs[PATH_MAX + 8], listing[PATH_MAX * 2];
	unsigned removed = 0, restored = 0, folders = 0;
	struct dirent *de;
	DIR *d;
	int rc = 0;

	if (argc != 2 || !strcmp(argv[1], "--help")) {
		fprintf(argc == 2 ? stdout : stderr, "usage: powercut_restore STATE\n");
		return argc == 2 ? 0 : 2;
	}
	snprintf(dirs, sizeof(dirs), "%s/dirs", argv[1]);
	if (!(d = opendir(dirs))) {
		fprintf(stderr, "powercut_restore: %s: %s\n", dirs, strerror(errno));
		return 1;
	}
	while ((de = readdir(d)) != NULL) {
		if (de->d_name[0] == '.' || strstr(de->d_name, ".tmp"))
			continue;
		snprintf(listing, sizeof(listing), "%s/%s", dirs, de->d_name);
		if (restore_dir(argv[1], listing, &removed, &restored))
			rc = 1;
		folders++;
	}
	closedir(d);
	printf("powercut: %u folders, %u names lost, %u files set to their durable content\n",
	       folders, removed, restored);
	return rc;
}
