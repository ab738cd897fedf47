/*
 * libvtpowercut.so: the tracing half of tests/powercut/powercut.h. The
 * library's own file operations go to the real functions (dlsym RTLD_NEXT);
 * one recursive lock serialises the trace.
 */
#include "tests/powercut/powercut.h"

#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static int (*real_open)(const char *, int, ...);
static int (*real_rename)(const char *, const char *);
static int (*real_unlink)(const char *);
static int (*real_link)(const char *, const char *);
static int (*real_fsync)(int);
static int (*real_fdatasync)(int);

static char root[PATH_MAX], state[PATH_MAX];
static size_t root_len;
static pid_t owner;
static bool on;
static pthread_mutex_t mu = PTHREAD_RECURSIVE_MUTEX_INITIALIZER_NP;

struct ino_id {
	dev_t dev;
	ino_t ino;
	unsigned long id;
};
static struct ino_id *ids;
static size_t n_ids, cap_ids;
static unsigned long next_id = 1;

__attribute__((constructor)) static void pc_init(void)
{
	const char *r = getenv(PC_ENV_ROOT), *s = getenv(PC_ENV_STATE);
	char p[PATH_MAX + 16];

	real_open = (int (*)(const char *, int, ...))dlsym(RTLD_NEXT, "open");
	real_rename = (int (*)(const char *, const char *))dlsym(RTLD_NEXT, "rename");
	real_unlink = (int (*)(const char *))dlsym(RTLD_NEXT, "unlink");
	real_link = (int (*)(const char *, const char *))dlsym(RTLD_NEXT, "link");
	real_fsync = (int (*)(int))dlsym(RTLD_NEXT, "fsync");
	real_fdatasync = (int (*)(int))dlsym(RTLD_NEXT, "fdatasync");
	if (!r || !s || !*r || !*s || strlen(r) >= sizeof(root) || strlen(s) >= sizeof(state))
		return;
	snprintf(root, sizeof(root), "%s", r);
	while (strlen(root) > 1 && root[strlen(root) - 1] == '/')
		root[strlen(root) - 1] = 0;
	root_len = strlen(root);
	snprintf(state, sizeof(state), "%s", s);
	snprintf(p, sizeof(p), "%s/files", state);
	mkdir(state, 0700);
	mkdir(p, 0700);
	snprintf(p, sizeof(p), "%s/dirs", state);
	mkdir(p, 0700);
	owner = getpid();
	on = true;
}

/* Traced: our own process (not a forked worker), a path under the root. */
static bool traced(const char *path)
{
	return on && getpid() == owner && path && path[0] == '/' &&
	       !strncmp(path, root, root_len) && (path[root_len] == '/' || !path[root_len]);
}

static void dir_of(const char *path, char *dir, size_t size)
{
	const char *slash = strrchr(path, '/');
	size_t n = slash && slash != path ? (size_t)(slash - path) : 1;

	snprintf(dir, size, "%.*s", (int)n, path);
}

/* Copy what fd (or path, if fd < 0) holds to state/files/ID, replacing it whole. */
static void save_content(unsigned long id, int fd, const char *path)
{
	char dst[PATH_MAX + 64], tmp[PATH_MAX + 72], buf[65536], self[64];
	off_t off = 0;
	int in, out;

	/* the fd may be write-only: read the same file through a new descriptor */
	if (fd >= 0) {
		snprintf(self, sizeof(self), "/proc/self/fd/%d", fd);
		path = self;
	}
	in = real_open(path, O_RDONLY | O_CLOEXEC);

	snprintf(dst, sizeof(dst), "%s/files/%lu", state, id);
	snprintf(tmp, sizeof(tmp), "%s.tmp", dst);
	out = real_open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
	if (out < 0) {
		if (in >= 0)
			close(in);
		return;
	}
	if (in >= 0)
		for (;;) {
			ssize_t n = pread(in, buf, sizeof(buf), off);
			if (n <= 0 || write(out, buf, (size_t)n) != n)
				break;
			off += n;
		}
	close(out);
	if (in >= 0)
		close(in);
	real_rename(tmp, dst);
}

static struct ino_id *find(dev_t dev, ino_t ino)
{
	for (size_t i = 0; i < n_ids; i++)
		if (ids[i].dev == dev && ids[i].ino == ino)
			return &ids[i];
	return NULL;
}

/* The trace's id of the file at path (st: its lstat), its content saved when first seen. */
static unsigned long id_for(const struct stat *st, const char *path, int fd)
{
	struct ino_id *e = find(st->st_dev, st->st_ino);

	if (e)
		return e->id;
	if (n_ids == cap_ids) {
		size_t cap = cap_ids ? 2 * cap_ids : 256;
		struct ino_id *n = realloc(ids, cap * sizeof(*n));
		if (!n)
			abort(); /* a test tool: out of memory is the end */
		ids = n;
		cap_ids = cap;
	}
	ids[n_ids] = (struct ino_id){st->st_dev, st->st_ino, next_id++};
	save_content(ids[n_ids].id, fd, path);
	return ids[n_ids++].id;
}

/* The inode is gone (its last name removed): a new file may reuse its number. */
static void forget(const struct stat *st)
{
	struct ino_id *e = find(st->st_dev, st->st_ino);

	if (e && st->st_nlink <= 1)
		*e = ids[--n_ids];
}

static unsigned long hash(const char *s)
{
	unsigned long h = 1469598103934665603ul;

	while (*s)
		h = (h ^ (unsigned char)*s++) * 1099511628211ul;
	return h;
}

/* Write dir's listing (regular files: name and id) as its durable one. */
static void save_listing(const char *dir)
{
	char dst[PATH_MAX + 64], tmp[PATH_MAX + 72], p[PATH_MAX * 2];
	DIR *d = opendir(dir);
	struct dirent *e;
	FILE *f;
	int fd;

	if (!d)
		return;
	snprintf(dst, sizeof(dst), "%s/dirs/%016lx", state, hash(dir));
	snprintf(tmp, sizeof(tmp), "%s.tmp", dst);
	fd = real_open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
	if (fd < 0 || !(f = fdopen(fd, "w"))) {
		if (fd >= 0)
			close(fd);
		closedir(d);
		return;
	}
	fprintf(f, "%s\n", dir);
	while ((e = readdir(d)) != NULL) {
		struct stat st;
		snprintf(p, sizeof(p), "%s/%s", dir, e->d_name);
		if (lstat(p, &st) || !S_ISREG(st.st_mode))
			continue;
		fprintf(f, "%s %lu\n", e->d_name, id_for(&st, p, -1));
	}
	fclose(f);
	closedir(d);
	real_rename(tmp, dst);
}

/* Before a name changes in dir: its listing as first seen is its durable one. */
static void track_dir(const char *dir)
{
	char dst[PATH_MAX + 64];

	snprintf(dst, sizeof(dst), "%s/dirs/%016lx", state, hash(dir));
	if (access(dst, F_OK) != 0)
		save_listing(dir);
}

static void before_name_change(const char *path)
{
	char dir[PATH_MAX];
	struct stat st;

	dir_of(path, dir, sizeof(dir));
	track_dir(dir);
	if (lstat(path, &st) == 0 && S_ISREG(st.st_mode))
		id_for(&st, path, -1);
}

static int traced_open(const char *path, int flags, mode_t mode)
{
	bool writes = (flags & (O_WRONLY | O_RDWR | O_CREAT | O_TRUNC)) != 0;
	int fd;

	if (!writes || !traced(path))
		return real_open(path, flags, mode);
	pthread_mutex_lock(&mu);
	before_name_change(path); /* a create adds a name; O_TRUNC needs the old content */
	fd = real_open(path, flags, mode);
	if (fd >= 0) {
		struct stat st;
		if (fstat(fd, &st) == 0 && S_ISREG(st.st_mode))
			id_for(&st, path, fd);
	}
	pthread_mutex_unlock(&mu);
	return fd;
}

int open(const char *path, int flags, ...)
{
	mode_t mode = 0;

	if (flags & (O_CREAT | O_TMPFILE)) {
		va_list ap;
		va_start(ap, flags);
		mode = (mode_t)va_arg(ap, int);
		va_end(ap);
	}
	return traced_open(path, flags, mode);
}

int open64(const char *path, int flags, ...)
{
	mode_t mode = 0;

	if (flags & (O_CREAT | O_TMPFILE)) {
		va_list ap;
		va_start(ap, flags);
		mode = (mode_t)va_arg(ap, int);
		va_end(ap);
	}
	return traced_open(path, flags, mode);
}

int rename(const char *from, const char *to)
{
	struct stat old;
	bool had_old;
	int rc;

	if (!traced(from) && !traced(to))
		return real_rename(from, to);
	pthread_mutex_lock(&mu);
	before_name_change(from);
	before_name_change(to);
	had_old = lstat(to, &old) == 0 && S_ISREG(old.st_mode);
	rc = real_rename(from, to);
	if (rc == 0 && had_old)
		forget(&old);
	pthread_mutex_unlock(&mu);
	return rc;
}

int unlink(const char *path)
{
	struct stat st;
	bool had;
	int rc;

	if (!traced(path))
		return real_unlink(path);
	pthread_mutex_lock(&mu);
	before_name_change(path);
	had = lstat(path, &st) == 0 && S_ISREG(st.st_mode);
	rc = real_unlink(path);
	if (rc == 0 && had)
		forget(&st);
	pthread_mutex_unlock(&mu);
	return rc;
}

int link(const char *from, const char *to)
{
	int rc;

	if (!traced(to))
		return real_link(from, to);
	pthread_mutex_lock(&mu);
	before_name_change(to);
	if (traced(from))
		before_name_change(from);
	rc = real_link(from, to);
	pthread_mutex_unlock(&mu);
	return rc;
}

/* After a successful sync of fd: its content (a file) or listing (a folder) is durable. */
static void synced(int fd)
{
	char link_path[64], path[PATH_MAX];
	struct stat st;
	ssize_t n;

	if (!on || getpid() != owner || fstat(fd, &st))
		return;
	snprintf(link_path, sizeof(link_path), "/proc/self/fd/%d", fd);
	n = readlink(link_path, path, sizeof(path) - 1);
	if (n <= 0)
		return;
	path[n] = 0;
	if (!traced(path))
		return;
	pthread_mutex_lock(&mu);
	if (S_ISDIR(st.st_mode)) {
		save_listing(path);
	} else if (S_ISREG(st.st_mode)) {
		char dir[PATH_MAX];
		dir_of(path, dir, sizeof(dir));
		track_dir(dir);
		save_content(id_for(&st, path, fd), fd, path);
	}
	pthread_mutex_unlock(&mu);
}

int fsync(int fd)
{
	int rc = real_fsync(fd);

	if (rc == 0)
		synced(fd);
	return rc;
}

int fdatasync(int fd)
{
	int rc = real_fdatasync(fd);

	if (rc == 0)
		synced(fd);
	return rc;
}
