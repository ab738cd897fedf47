/* Unit tests of daemon/journal: replay, and a file cut at every byte offset or corrupted. */
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "daemon/journal.h"
#include "tests/unit/check.h"

struct seen {
	uint64_t n;
	uint64_t last_seq;
	int bad;
};

static void count_cb(void *user, uint64_t seq, enum jr_type type, const void *payload,
		     size_t len)
{
	struct seen *s = user;
	char want[64];

	/* payload of record seq is "record <seq>" repeated (seq % 5) times */
	size_t n = 0;
	for (uint64_t k = 0; k < seq % 5; k++)
		n += (size_t)snprintf(want + n, sizeof(want) - n, "r%llu", (unsigned long long)seq);
	if (len != n || memcmp(payload, want, n) || type != (seq % 2 ? JR_STEP_DONE : JR_NOTE) ||
	    seq != s->last_seq + 1)
		s->bad++;
	s->last_seq = seq;
	s->n++;
}

static size_t make_payload(uint64_t seq, char *buf, size_t size)
{
	size_t n = 0;

	for (uint64_t k = 0; k < seq % 5; k++)
		n += (size_t)snprintf(buf + n, size - n, "r%llu", (unsigned long long)seq);
	return n;
}

#define N_REC 12

/* Write a journal of N_REC records; record end offsets into ends[]. */
static void write_journal(const char *path, size_t *ends)
{
	struct journal *j;
	struct vt_err err;

	unlink(path);
	CHECK_OK(jr_open(path, NULL, NULL, &j, NULL, &err));
	if (!j)
		return;
	for (uint64_t s = 1; s <= N_REC; s++) {
		char buf[64];
		size_t n = make_payload(s, buf, sizeof(buf));
		CHECK_OK(jr_append(j, s % 2 ? JR_STEP_DONE : JR_NOTE, buf, n, s % 3 == 0, &err));
		ends[s - 1] = (s == 1 ? 0 : ends[s - 2]) + JR_HEADER_BYTES + n + JR_TRAILER_BYTES;
	}
	jr_close(j);
}

static size_t read_file(const char *path, unsigned char *buf, size_t size)
{
	int fd = open(path, O_RDONLY);
	ssize_t n = fd >= 0 ? read(fd, buf, size) : -1;
	if (fd >= 0)
		close(fd);
	return n < 0 ? 0 : (size_t)n;
}

static void write_bytes(const char *path, const unsigned char *buf, size_t n)
{
	int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
	CHECK(fd >= 0);
	if (fd < 0)
		return;
	CHECK(write(fd, buf, n) == (ssize_t)n);
	close(fd);
}

static void test_roundtrip(void)
{
	char path[512];
	size_t ends[N_REC];
	struct journal *j = NULL;
	struct jr_replay_info info;
	struct seen s = {0, 0, 0};
	struct vt_err err;

	snprintf(path, sizeof(path), "%s/journal", check_tmpdir());
	write_journal(path, ends);
	CHECK_OK(jr_open(path, count_cb, &s, &j, &info, &err));
	CHECK(s.n == N_REC && s.bad == 0);
	CHECK(info.records == N_REC && info.discarded_bytes == 0 && info.valid_bytes == ends[N_REC - 1]);
	CHECK(j && jr_next_seq(j) == N_REC + 1);
	/* appending after replay continues the sequence */
	{
		char buf[64];
		size_t n = make_payload(N_REC + 1, buf, sizeof(buf));
		CHECK_OK(jr_append(j, (N_REC + 1) % 2 ? JR_STEP_DONE : JR_NOTE, buf, n, true, &err));
	}
	jr_close(j);
	s = (struct seen){0, 0, 0};
	CHECK_OK(jr_open(path, count_cb, &s, &j, &info, &err));
	CHECK(s.n == N_REC + 1 && s.bad == 0);
	jr_close(j);
}

/* A crash can cut the file anywhere: every prefix replays to the last whole record. */
static void test_cut_every_offset(void)
{
	char path[512], cut[600];
	size_t ends[N_REC], total;
	unsigned char buf[8192];
	int failures = 0;

	snprintf(path, sizeof(path), "%s/journal", check_tmpdir());
	snprintf(cut, sizeof(cut), "%s.cut", path);
	write_journal(path, ends);
	total = read_file(path, buf, sizeof(buf));
	CHECK(total == ends[N_REC - 1]);
	for (size_t len = 0; len <= total; len++) {
		struct journal *j = NULL;
		struct jr_replay_info info;
		struct seen s = {0, 0, 0};
		struct vt_err err;
		struct stat st;
		uint64_t whole = 0;
		while (whole < N_REC && ends[whole] <= len)
			whole++;
		write_bytes(cut, buf, len);
		if (jr_open(cut, count_cb, &s, &j, &info, &err) != 0 || s.n != whole || s.bad ||
		    info.valid_bytes != (whole ? ends[whole - 1] : 0) ||
		    info.discarded_bytes != len - info.valid_bytes)
			failures++;
		/* the torn tail is gone from the file, and the next append lands cleanly */
		if (stat(cut, &st) != 0 || (uint64_t)st.st_size != info.valid_bytes)
			failures++;
		if (j) {
			char p[64];
			size_t n = make_payload(whole + 1, p, sizeof(p));
			if (jr_append(j, (whole + 1) % 2 ? JR_STEP_DONE : JR_NOTE, p, n, false, &err))
				failures++;
			jr_close(j);
			j = NULL;
			s = (struct seen){0, 0, 0};
			if (jr_open(cut, count_cb, &s, &j, &info, &err) || s.n != whole + 1 || s.bad)
				failures++;
			jr_close(j);
		}
	}
	if (failures)
		printf("  %d failures over %zu cut offsets\n", failures, total + 1);
	CHECK(failures == 0);
}

/*
 * A flipped byte in the last record is a torn tail: that record goes, never
 * more. A flipped byte in any other record is damage in the middle: the
 * journal is refused (jr_open and jr_scan), the offset is named, and the
 * file keeps every byte (issue 17 E: a flip used to cut every record after it).
 */
static void test_corrupt_every_byte(void)
{
	char path[512], bad[600];
	size_t ends[N_REC], total;
	unsigned char buf[8192], after[8192];
	int failures = 0, refused = 0, cut = 0;

	snprintf(path, sizeof(path), "%s/journal", check_tmpdir());
	snprintf(bad, sizeof(bad), "%s.bad", path);
	write_journal(path, ends);
	total = read_file(path, buf, sizeof(buf));
	for (size_t off = 0; off < total; off++) {
		for (int pass = 0; pass < 2; pass++) {
			struct journal *j = NULL;
			struct jr_replay_info info;
			struct seen s = {0, 0, 0};
			struct vt_err err;
			uint64_t rec = 0;
			unsigned char save = buf[off];
			size_t start;
			char where[64];
			int rc;
			while (ends[rec] <= off)
				rec++;
			start = rec ? ends[rec - 1] : 0;
			buf[off] = pass ? (unsigned char)~save : (unsigned char)(save ^ 0x01);
			write_bytes(bad, buf, total);
			rc = jr_open(bad, count_cb, &s, &j, &info, &err);
			if (rec == N_REC - 1) {
				/* the last record: a torn tail, cut; the records before it survive */
				if (rc != 0 || s.n != rec || s.bad || info.valid_bytes != start)
					failures++;
				cut++;
			} else {
				snprintf(where, sizeof(where), "at offset %zu", start);
				if (rc != -VT_ECORRUPT || j || info.damaged_at != start ||
				    info.next_valid_at != ends[rec] ||
				    info.records_after != N_REC - 1 - rec || !strstr(err.msg, where) ||
				    read_file(bad, after, sizeof(after)) != total ||
				    memcmp(after, buf, total))
					failures++;
				s = (struct seen){0, 0, 0};
				if (jr_scan(bad, count_cb, &s, &info, &err) != -VT_ECORRUPT ||
				    s.n != rec || !strstr(err.msg, where))
					failures++;
				refused++;
			}
			buf[off] = save;
			jr_close(j);
		}
	}
	if (failures)
		printf("  %d failures over %zu corrupted bytes\n", failures, total);
	printf("  %d flips refused with the file unchanged, %d cut as a torn tail\n", refused,
	       cut);
	CHECK(failures == 0 && refused > 0 && cut > 0);
}

/*
 * Whole records out of order (one deleted, one repeated): the journal is
 * refused unchanged, and the message says what is wrong — a whole record with
 * the wrong number where record N was expected — rather than calling the
 * record damaged and naming its own offset as the next valid one.
 */
static void test_out_of_order_records(void)
{
	char path[512], bad[600];
	size_t ends[N_REC], total, n;
	unsigned char buf[8192], edited[8192], after[8192];

	snprintf(path, sizeof(path), "%s/journal", check_tmpdir());
	snprintf(bad, sizeof(bad), "%s.bad", path);
	write_journal(path, ends);
	total = read_file(path, buf, sizeof(buf));
	for (int repeat = 0; repeat < 2; repeat++) {
		struct journal *j = NULL;
		struct jr_replay_info info;
		struct seen s = {0, 0, 0};
		struct vt_err err;
		char want[96];
		uint64_t found_seq;
		/* delete record 4 (bytes ends[2]..ends[3]), or insert record 3 again after itself */
		if (repeat) {
			n = 0;
			memcpy(edited, buf, ends[2]);
			n += ends[2];
			memcpy(edited + n, buf + ends[1], ends[2] - ends[1]);
			n += ends[2] - ends[1];
			memcpy(edited + n, buf + ends[2], total - ends[2]);
			n += total - ends[2];
			found_seq = 3;
		} else {
			memcpy(edited, buf, ends[2]);
			memcpy(edited + ends[2], buf + ends[3], total - ends[3]);
			n = total - (ends[3] - ends[2]);
			found_seq = 5;
		}
		write_bytes(bad, edited, n);
		CHECK(jr_open(bad, count_cb, &s, &j, &info, &err) == -VT_ECORRUPT && !j);
		CHECK(s.n == 3 && !s.bad);
		CHECK(info.damaged_at == ends[2] && info.next_valid_at == ends[2]);
		CHECK(info.out_of_order_seq == found_seq);
		CHECK(info.records_after == (repeat ? N_REC - 2 : N_REC - 4));
		snprintf(want, sizeof(want), "record 4 was expected at offset %zu, but a whole record %llu",
			 ends[2], (unsigned long long)found_seq);
		CHECK(strstr(err.msg, want) != NULL);
		if (!strstr(err.msg, want))
			printf("  message: %s\n", err.msg);
		CHECK(read_file(bad, after, sizeof(after)) == n && !memcmp(after, edited, n));
		CHECK(jr_scan(bad, NULL, NULL, &info, &err) == -VT_ECORRUPT && strstr(err.msg, want));
		jr_close(j);
	}
}

static void test_garbage_file(void)
{
	char path[512];
	unsigned char junk[3000];
	struct journal *j = NULL;
	struct jr_replay_info info;
	struct vt_err err;

	snprintf(path, sizeof(path), "%s/journal", check_tmpdir());
	for (size_t i = 0; i < sizeof(junk); i++)
		junk[i] = (unsigned char)(i * 131 + 7);
	/* a plausible header announcing a huge payload */
	memcpy(junk, "VTJR\xff\xff\xff\x7f\x01\0\0\0\0\0\0\0", 16);
	write_bytes(path, junk, sizeof(junk));
	CHECK_OK(jr_open(path, NULL, NULL, &j, &info, &err));
	CHECK(info.records == 0 && info.discarded_bytes == sizeof(junk));
	CHECK(j && jr_next_seq(j) == 1);
	jr_close(j);
	CHECK(jr_open("/nonexistent/dir/journal", NULL, NULL, &j, &info, &err) < 0 && !j);
	CHECK(strstr(err.msg, "/nonexistent/dir/journal") != NULL);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_roundtrip);
	RUN(test_cut_every_offset);
	RUN(test_corrupt_every_byte);
	RUN(test_out_of_order_records);
	RUN(test_garbage_file);
	return check_done();
}
