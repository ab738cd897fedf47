#include "daemon/journal.h"

#include <errno.h>
#include <stdbool.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "lib/atomic_file.h"
#include "lib/crashpoint.h"
#include "lib/crc32.h"
#include "lib/log.h"

#define JR_MAGIC 0x524a5456u /* "VTJR" little-endian */

struct journal {
	int fd;
	char path[4096];
	uint64_t next_seq;
	uint64_t size;          /* bytes of valid records */
};

static void put_u32(unsigned char *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

static uint32_t get_u32(const unsigned char *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
	       (uint32_t)p[3] << 24;
}

void jr_put_u64(unsigned char *p, uint64_t v)
{
	for (int i = 0; i < 8; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

uint64_t jr_get_u64(const unsigned char *p)
{
	uint64_t v = 0;

	for (int i = 7; i >= 0; i--)
		v = v << 8 | p[i];
	return v;
}

static ssize_t read_full(int fd, void *buf, size_t n)
{
	size_t got = 0;

	while (got < n) {
		ssize_t r = read(fd, (char *)buf + got, n - got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return -1;
		if (r == 0)
			break;
		got += (size_t)r;
	}
	return (ssize_t)got;
}

static int write_full(int fd, const void *buf, size_t n)
{
	size_t done = 0;

	while (done < n) {
		ssize_t w = write(fd, (const char *)buf + done, n - done);
		if (w < 0 && errno == EINTR)
			continue;
		if (w < 0)
			return -errno;
		if (w == 0)
			return -EIO;
		done += (size_t)w;
	}
	return 0;
}

/* Whether buf[0, n) starts with one whole record whose CRC checks; its size into *size. */
static bool record_at(const unsigned char *buf, size_t n, size_t *size)
{
	uint32_t len;

	if (n < JR_HEADER_BYTES + JR_TRAILER_BYTES || get_u32(buf) != JR_MAGIC)
		return false;
	len = get_u32(buf + 4);
	if (len > JR_MAX_PAYLOAD || n - JR_HEADER_BYTES - JR_TRAILER_BYTES < len)
		return false;
	if (vt_crc32(0, buf, JR_HEADER_BYTES + len) != get_u32(buf + JR_HEADER_BYTES + len))
		return false;
	*size = JR_HEADER_BYTES + len + JR_TRAILER_BYTES;
	return true;
}

/*
 * After the first bad record at off: is there a whole record anywhere in the
 * rest of the file? A crash or a failed append can only leave a torn *tail*
 * (one write, cut short); a whole record after the damage means the damage
 * is in the middle, and cutting there would lose finished work. Returns 1
 * with the first such record's offset and how many whole records follow it
 * back to back, 0 if there is none, or -errno. The record seq itself, whole
 * now at off, was still being appended while a reader (jr_scan) read it:
 * that is the live tail, not damage.
 */
static int find_record_after(int fd, uint64_t off, uint64_t seq, uint64_t *at, uint64_t *count)
{
	const uint64_t cap = (uint64_t)256 << 20; /* journals are a few MB; look this far */
	unsigned char *buf;
	struct stat st;
	size_t n, got = 0;
	int found = 0;

	if (fstat(fd, &st) < 0)
		return -errno;
	if ((uint64_t)st.st_size <= off)
		return 0;
	n = (size_t)((uint64_t)st.st_size - off > cap ? cap : (uint64_t)st.st_size - off);
	buf = malloc(n);
	if (!buf)
		return -ENOMEM;
	while (got < n) {
		ssize_t r = pread(fd, buf + got, n - got, (off_t)(off + got));
		if (r < 0 && errno == EINTR)
			continue;
		if (r <= 0)
			break;
		got += (size_t)r;
	}
	for (size_t p = 0; p < got && !found; p++) {
		size_t size;
		if (buf[p] != 'V' || !record_at(buf + p, got - p, &size))
			continue;
		if (p == 0 && jr_get_u64(buf + 8) == seq)
			break;
		found = 1;
		*at = off + p;
		*count = 0;
		while (p < got && record_at(buf + p, got - p, &size)) {
			++*count;
			p += size;
		}
	}
	free(buf);
	return found;
}

/* Replay records from offset 0; returns 0 and the valid size, or a read error. */
static int replay(struct journal *j, jr_replay_fn fn, void *user, struct jr_replay_info *info,
		  const char **why)
{
	unsigned char hdr[JR_HEADER_BYTES], tr[JR_TRAILER_BYTES];
	unsigned char *payload = NULL;
	uint64_t off = 0;
	int rc = 0;

	*why = NULL;
	info->damaged_at = info->next_valid_at = info->records_after = 0;
	info->out_of_order_seq = 0;
	if (lseek(j->fd, 0, SEEK_SET) < 0)
		return -errno;
	j->next_seq = 1;
	for (;;) {
		ssize_t r = read_full(j->fd, hdr, sizeof(hdr));
		uint32_t len, crc;
		uint64_t seq;
		if (r < 0) {
			rc = -errno;
			break;
		}
		if (r == 0)
			break;
		if ((size_t)r < sizeof(hdr)) {
			*why = "record header cut short";
			break;
		}
		if (get_u32(hdr) != JR_MAGIC) {
			*why = "bad record magic";
			break;
		}
		len = get_u32(hdr + 4);
		seq = jr_get_u64(hdr + 8);
		if (len > JR_MAX_PAYLOAD) {
			*why = "record length out of range";
			break;
		}
		if (seq != j->next_seq) {
			*why = "sequence number out of order";
			info->out_of_order_seq = seq;
			break;
		}
		free(payload);
		payload = malloc(len ? len : 1);
		if (!payload) {
			rc = -ENOMEM;
			break;
		}
		r = read_full(j->fd, payload, len);
		if (r < 0) {
			rc = -errno;
			break;
		}
		if ((size_t)r < len) {
			*why = "record payload cut short";
			break;
		}
		r = read_full(j->fd, tr, sizeof(tr));
		if (r < 0) {
			rc = -errno;
			break;
		}
		if ((size_t)r < sizeof(tr)) {
			*why = "record CRC cut short";
			break;
		}
		crc = vt_crc32(vt_crc32(0, hdr, sizeof(hdr)), payload, len);
		if (crc != get_u32(tr)) {
			*why = "record CRC mismatch";
			break;
		}
		if (fn)
			fn(user, seq, (enum jr_type)(hdr[16] | hdr[17] << 8), payload, len);
		off += sizeof(hdr) + len + sizeof(tr);
		j->next_seq++;
		info->records++;
	}
	free(payload);
	j->size = off;
	info->valid_bytes = off;
	if (!rc && *why) {
		uint64_t at = 0, count = 0;
		int found = find_record_after(j->fd, off, j->next_seq, &at, &count);
		if (found < 0)
			return found;
		if (found && at != off)
			info->out_of_order_seq = 0; /* the header only looked whole */
		if (found) {
			info->damaged_at = off;
			info->next_valid_at = at;
			info->records_after = count;
		}
	}
	return rc;
}

/* The refusal for a journal damaged in the middle: offset, reason, what follows. */
static int damaged(const char *path, const struct journal *j, const struct jr_replay_info *info,
		   const char *why, struct vt_err *err)
{
	if (info->out_of_order_seq && info->next_valid_at == info->damaged_at)
		return vt_errf(err, -VT_ECORRUPT,
			       "journal %s: record %llu was expected at offset %llu, but a whole "
			       "record %llu is there, with %llu whole record%s from that offset: "
			       "records are missing, repeated or spliced in; nothing was changed "
			       "(restore the journal from a copy, or move the scan aside)",
			       path, (unsigned long long)j->next_seq,
			       (unsigned long long)info->damaged_at,
			       (unsigned long long)info->out_of_order_seq,
			       (unsigned long long)info->records_after,
			       info->records_after == 1 ? "" : "s");
	return vt_errf(err, -VT_ECORRUPT,
		       "journal %s: record %llu at offset %llu is damaged (%s), but %llu whole "
		       "record%s follow%s from offset %llu: the damage is not a torn tail; "
		       "nothing was changed (restore the journal from a copy, or move the scan "
		       "aside)",
		       path, (unsigned long long)j->next_seq, (unsigned long long)info->damaged_at,
		       why ? why : "unreadable", (unsigned long long)info->records_after,
		       info->records_after == 1 ? "" : "s", info->records_after == 1 ? "s" : "",
		       (unsigned long long)info->next_valid_at);
}

int jr_open(const char *path, jr_replay_fn fn, void *user, struct journal **out,
	    struct jr_replay_info *info, struct vt_err *err)
{
	struct jr_replay_info local;
	struct journal *j;
	const char *why;
	struct stat st;
	int rc;

	*out = NULL;
	if (!info)
		info = &local;
	memset(info, 0, sizeof(*info));
	if (strlen(path) >= sizeof(j->path))
		return vt_errf(err, -ENAMETOOLONG, "journal %s: path too long", path);
	j = calloc(1, sizeof(*j));
	if (!j)
		return vt_errf(err, -ENOMEM, "journal %s: out of memory", path);
	snprintf(j->path, sizeof(j->path), "%s", path);
	j->fd = open(path, O_RDWR | O_CLOEXEC);
	if (j->fd < 0 && errno == ENOENT) {
		/*
		 * A new journal's name is made durable before its first record
		 * counts: a power cut must not lose the file whose records say
		 * what is done (daemon_powercut caught this). Mode 0644 less the
		 * umask (spool_access).
		 */
		j->fd = open(path, O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
		if (j->fd >= 0 && (rc = af_sync_dir(path, err))) {
			close(j->fd);
			goto out_free;
		}
	}
	if (j->fd < 0) {
		rc = vt_errf(err, -errno, "journal %s: %s", path, strerror(errno));
		goto out_free;
	}
	if (fstat(j->fd, &st) < 0) {
		rc = vt_errf(err, -errno, "journal %s: %s", path, strerror(errno));
		goto out_close;
	}
	rc = replay(j, fn, user, info, &why);
	if (rc) {
		rc = vt_errf(err, rc, "journal %s: read failed: %s", path, vt_strerror(rc));
		goto out_close;
	}
	if (info->records_after) {
		rc = damaged(path, j, info, why, err);
		goto out_close;
	}
	if ((uint64_t)st.st_size > j->size) {
		info->discarded_bytes = (uint64_t)st.st_size - j->size;
		vt_warn("journal", "%s: %s at offset %llu: discarding %llu bytes after record %llu",
			path, why ? why : "trailing bytes", (unsigned long long)j->size,
			(unsigned long long)info->discarded_bytes,
			(unsigned long long)(j->next_seq - 1));
		if (ftruncate(j->fd, (off_t)j->size) < 0 || fsync(j->fd) < 0) {
			rc = vt_errf(err, -errno, "journal %s: cannot cut the torn tail: %s", path,
				     strerror(errno));
			goto out_close;
		}
	}
	if (lseek(j->fd, (off_t)j->size, SEEK_SET) < 0) {
		rc = vt_errf(err, -errno, "journal %s: %s", path, strerror(errno));
		goto out_close;
	}
	*out = j;
	return 0;
out_close:
	close(j->fd);
out_free:
	free(j);
	return rc;
}

int jr_scan(const char *path, jr_replay_fn fn, void *user, struct jr_replay_info *info,
	    struct vt_err *err)
{
	struct jr_replay_info local;
	struct journal j;
	const char *why;
	int rc;

	if (!info)
		info = &local;
	memset(info, 0, sizeof(*info));
	memset(&j, 0, sizeof(j));
	j.fd = open(path, O_RDONLY | O_CLOEXEC);
	if (j.fd < 0)
		return vt_errf(err, -errno, "journal %s: %s", path, strerror(errno));
	rc = replay(&j, fn, user, info, &why);
	close(j.fd);
	if (rc)
		return vt_errf(err, rc, "journal %s: read failed: %s", path, vt_strerror(rc));
	if (info->records_after)
		return damaged(path, &j, info, why, err);
	return 0;
}

int jr_append(struct journal *j, enum jr_type type, const void *payload, size_t len,
	      bool sync, struct vt_err *err)
{
	size_t total = JR_HEADER_BYTES + len + JR_TRAILER_BYTES;
	unsigned char *rec;
	uint32_t crc;
	int rc;

	if (len > JR_MAX_PAYLOAD)
		return vt_errf(err, -VT_ERANGE, "journal %s: record of %zu bytes is too large",
			       j->path, len);
	rec = malloc(total);
	if (!rec)
		return vt_errf(err, -ENOMEM, "journal %s: out of memory", j->path);
	put_u32(rec, JR_MAGIC);
	put_u32(rec + 4, (uint32_t)len);
	jr_put_u64(rec + 8, j->next_seq);
	rec[16] = (unsigned char)type;
	rec[17] = (unsigned char)((unsigned)type >> 8);
	rec[18] = rec[19] = 0;
	if (len)
		memcpy(rec + JR_HEADER_BYTES, payload, len);
	crc = vt_crc32(0, rec, JR_HEADER_BYTES + len);
	put_u32(rec + JR_HEADER_BYTES + len, crc);
	rc = write_full(j->fd, rec, total);
	free(rec);
	if (rc) {
		/* cut a torn record back so the next append starts on a boundary */
		if (ftruncate(j->fd, (off_t)j->size) < 0 ||
		    lseek(j->fd, (off_t)j->size, SEEK_SET) < 0)
			vt_error("journal", "%s: cannot cut a failed append back: %s", j->path,
				 strerror(errno));
		return vt_errf(err, rc, "journal %s: append failed: %s", j->path,
			       vt_strerror(rc));
	}
	j->size += total;
	j->next_seq++;
	crash_point("journal.appended"); /* written, not yet synced */
	if (sync && fdatasync(j->fd) < 0) {
		rc = -errno;
		return vt_errf(err, rc, "journal %s: fsync failed: %s", j->path, strerror(-rc));
	}
	return 0;
}

int jr_sync(struct journal *j, struct vt_err *err)
{
	if (fdatasync(j->fd) < 0)
		return vt_errf(err, -errno, "journal %s: fsync failed: %s", j->path,
			       strerror(errno));
	return 0;
}

uint64_t jr_next_seq(const struct journal *j) { return j->next_seq; }

void jr_close(struct journal *j)
{
	if (!j)
		return;
	close(j->fd);
	free(j);
}
