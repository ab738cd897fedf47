#include "lib/atomic_file.h"

#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <limits.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int af_tmp_path(const char *path, char *buf, size_t size)
{
	int n = snprintf(buf, size, "%s.tmp", path);

	return (n < 0 || (size_t)n >= size) ? -ENAMETOOLONG : 0;
}

int af_sync_dir(const char *path, struct vt_err *err)
{
	char copy[PATH_MAX];
	int fd, rc = 0;

	if (snprintf(copy, sizeof(copy), "%s", path) >= (int)sizeof(copy))
		return vt_errf(err, -ENAMETOOLONG, "path too long: %s", path);
	const char *dir = dirname(copy);
	fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
	if (fd < 0)
		return vt_errf(err, -errno, "open folder %s: %s", dir, strerror(errno));
	if (fsync(fd) < 0)
		rc = vt_errf(err, -errno, "fsync folder %s: %s", dir, strerror(errno));
	close(fd);
	return rc;
}

int af_sync_file(const char *path, struct vt_err *err)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);

	if (fd < 0)
		return vt_errf(err, -errno, "open %s: %s", path, strerror(errno));
	if (fsync(fd) < 0) {
		int e = errno;
		close(fd);
		return vt_errf(err, -e, "fsync %s: %s", path, strerror(e));
	}
	close(fd);
	return 0;
}

int af_commit(const char *tmp, const char *path, struct vt_err *err)
{
	int rc = af_sync_file(tmp, err);

	if (rc)
		return rc;
	if (rename(tmp, path) < 0)
		return vt_errf(err, -errno, "rename %s to %s: %s", tmp, path, strerror(errno));
	return af_sync_dir(path, err);
}

void af_abort(const char *tmp)
{
	if (tmp)
		unlink(tmp);
}

int af_write(const char *path, const void *buf, size_t len, struct vt_err *err)
{
	char tmp[PATH_MAX];
	const char *p = buf;
	int fd, rc;

	if (af_tmp_path(path, tmp, sizeof(tmp)))
		return vt_errf(err, -ENAMETOOLONG, "path too long: %s", path);
	fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (fd < 0)
		return vt_errf(err, -errno, "create %s: %s", tmp, strerror(errno));
	while (len) {
		ssize_t w = write(fd, p, len);
		if (w < 0 && errno == EINTR)
			continue;
		if (w < 0) {
			rc = vt_errf(err, -errno, "write %s: %s", tmp, strerror(errno));
			close(fd);
			af_abort(tmp);
			return rc;
		}
		p += w;
		len -= (size_t)w;
	}
	if (close(fd) < 0) {
		rc = vt_errf(err, -errno, "close %s: %s", tmp, strerror(errno));
		af_abort(tmp);
		return rc;
	}
	rc = af_commit(tmp, path, err);
	if (rc)
		af_abort(tmp);
	return rc;
}

int af_mkdirs(const char *path, struct vt_err *err)
{
	char buf[PATH_MAX];
	size_t n = strlen(path);

	if (n >= sizeof(buf))
		return vt_errf(err, -ENAMETOOLONG, "path too long: %s", path);
	memcpy(buf, path, n + 1);
	for (size_t i = 1; i <= n; i++) {
		if (buf[i] != '/' && buf[i] != 0)
			continue;
		char c = buf[i];
		buf[i] = 0;
		if (mkdir(buf, 0755) == 0) {
			/* a new folder's name is durable before anything is put in it */
			int rc = af_sync_dir(buf, err);
			if (rc)
				return rc;
		} else if (errno != EEXIST) {
			return vt_errf(err, -errno, "mkdir %s: %s", buf, strerror(errno));
		}
		buf[i] = c;
	}
	return 0;
}
