/*
 * fuzz_journal — journal replay (daemon/journal.h, DESIGN §7).
 *
 * Each input is a journal file, replayed as it is and again with the CRC of
 * every record whose header is plausible recomputed (so replay reaches
 * sequence, length and mid-file damage logic rather than stopping at the
 * first CRC). For each: jr_scan replays records numbered 1, 2, 3 ... and
 * changes no byte; -VT_ECORRUPT exactly when whole records follow the
 * damage, with the offset in the message and in the info. jr_open agrees
 * with jr_scan on every record; when it refuses the journal the file is
 * byte-identical, otherwise it is cut to exactly the valid prefix, the next
 * sequence number follows the last record, and a record appended then
 * replays after the others.
 */
#include "tests/fuzz/fuzz.h"

#include <inttypes.h>

#include "daemon/journal.h"

#define MAX_SEEN 4096

struct seen {
	size_t n;
	uint64_t bytes;
	bool order_ok;
	struct {
		uint64_t seq;
		unsigned type;
		size_t len;
		uint32_t crc;
	} r[MAX_SEEN];
};

static struct seen seen_scan, seen_open, seen_after;

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static void on_record(void *user, uint64_t seq, enum jr_type type, const void *payload,
		      size_t len)
{
	struct seen *s = user;

	FUZZ_CHECK(len <= JR_MAX_PAYLOAD, "payload of %zu bytes", len);
	if (seq != s->n + 1)
		s->order_ok = false;
	if (s->n < MAX_SEEN) {
		s->r[s->n].seq = seq;
		s->r[s->n].type = (unsigned)type;
		s->r[s->n].len = len;
		s->r[s->n].crc = vt_crc32(0, payload, len);
	}
	s->n++;
	s->bytes += JR_HEADER_BYTES + len + JR_TRAILER_BYTES;
}

static void seen_reset(struct seen *s)
{
	s->n = 0;
	s->bytes = 0;
	s->order_ok = true;
}

static bool seen_same(const struct seen *a, const struct seen *b)
{
	if (a->n != b->n || a->bytes != b->bytes)
		return false;
	for (size_t i = 0; i < a->n && i < MAX_SEEN; i++)
		if (a->r[i].seq != b->r[i].seq || a->r[i].type != b->r[i].type ||
		    a->r[i].len != b->r[i].len || a->r[i].crc != b->r[i].crc)
			return false;
	return true;
}

/* Recompute the CRC of every record whose magic and length fit. */
static void fix_crcs(unsigned char *b, size_t n)
{
	size_t off = 0;

	while (off + JR_HEADER_BYTES + JR_TRAILER_BYTES <= n) {
		uint32_t len = fuzz_get_u32(b + off + 4);
		if (memcmp(b + off, "VTJR", 4) != 0 && fuzz_get_u32(b + off) != 0x524a5456u) {
			off++;
			continue;
		}
		if (len > JR_MAX_PAYLOAD || len > n - off - JR_HEADER_BYTES - JR_TRAILER_BYTES) {
			off++;
			continue;
		}
		fuzz_fix_crc(b, n, off, JR_HEADER_BYTES + len, off + JR_HEADER_BYTES + len);
		off += JR_HEADER_BYTES + len + JR_TRAILER_BYTES;
	}
}

static void check(const unsigned char *data, size_t size)
{
	struct jr_replay_info si, oi, ai;
	struct vt_err err = { { 0 } }, oerr = { { 0 } };
	struct journal *j = NULL;
	unsigned char *now;
	size_t now_size;
	const char *path = fuzz_write("journal", data, size);
	char at[32];
	int rc, orc;

	seen_reset(&seen_scan);
	rc = jr_scan(path, on_record, &seen_scan, &si, &err);
	FUZZ_CHECK(rc == 0 || rc == -VT_ECORRUPT, "jr_scan %d: %s", rc, err.msg);
	FUZZ_CHECK(seen_scan.order_ok, "records out of order");
	FUZZ_CHECK(si.records == seen_scan.n && si.valid_bytes == seen_scan.bytes &&
			   si.valid_bytes <= size,
		   "info: %" PRIu64 " records, %" PRIu64 " bytes; saw %zu, %" PRIu64, si.records,
		   si.valid_bytes, seen_scan.n, seen_scan.bytes);
	FUZZ_CHECK((rc == -VT_ECORRUPT) == (si.records_after > 0), "rc %d with %" PRIu64
		   " records after the damage", rc, si.records_after);
	if (rc) {
		snprintf(at, sizeof(at), "%" PRIu64, si.damaged_at);
		FUZZ_CHECK_ERR(rc, &err);
		FUZZ_CHECK(strstr(err.msg, at), "message does not name offset %s: %s", at, err.msg);
		/* >=: a whole record out of sequence is itself the damage and the next record */
		FUZZ_CHECK(si.damaged_at == si.valid_bytes && si.next_valid_at >= si.damaged_at &&
				   si.next_valid_at < size,
			   "damage at %" PRIu64 ", next record at %" PRIu64, si.damaged_at,
			   si.next_valid_at);
	}
	now = fuzz_slurp(path, &now_size);
	FUZZ_CHECK(now && now_size == size && !memcmp(now, data, size), "jr_scan changed the file");
	free(now);

	seen_reset(&seen_open);
	orc = jr_open(path, on_record, &seen_open, &j, &oi, &oerr);
	FUZZ_CHECK(orc == rc, "jr_open %d, jr_scan %d: %s", orc, rc, oerr.msg);
	FUZZ_CHECK(seen_same(&seen_scan, &seen_open), "jr_open and jr_scan replay differently");
	now = fuzz_slurp(path, &now_size);
	FUZZ_CHECK(now != NULL, "journal gone");
	if (orc) {
		FUZZ_CHECK(j == NULL, "refused journal returned open");
		FUZZ_CHECK(now_size == size && !memcmp(now, data, size), "a refused journal changed");
		free(now);
		return;
	}
	FUZZ_CHECK(j != NULL, "no journal");
	FUZZ_CHECK(now_size == si.valid_bytes && !memcmp(now, data, now_size) &&
			   oi.discarded_bytes == size - si.valid_bytes,
		   "cut to %zu bytes, valid %" PRIu64 ", discarded %" PRIu64, now_size,
		   si.valid_bytes, oi.discarded_bytes);
	free(now);
	FUZZ_CHECK(jr_next_seq(j) == si.records + 1, "next seq %" PRIu64 " after %" PRIu64,
		   jr_next_seq(j), si.records);
	rc = jr_append(j, JR_NOTE, "{}", 2, false, &err);
	FUZZ_CHECK(rc == 0, "jr_append: %s", err.msg);
	jr_close(j);
	seen_reset(&seen_after);
	rc = jr_scan(path, on_record, &seen_after, &ai, &err);
	FUZZ_CHECK(rc == 0 && ai.records == si.records + 1 && seen_after.order_ok,
		   "after an append: rc %d, %" PRIu64 " records (was %" PRIu64 ")", rc, ai.records,
		   si.records);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	fuzz_with_fixed_crcs(data, size, (1u << 20), check, fix_crcs);
	return 0;
}
