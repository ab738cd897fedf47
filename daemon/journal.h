/*
 * journal — the scan's append-only log of finished work (DESIGN §7).
 *
 * One record per finished step (a capture step whose files are committed, a
 * finished position, a job result, the scan's start and end). After a crash
 * or power cut scannerd replays the journal and resumes at the first step not
 * recorded: nothing finished is done twice, nothing is lost.
 *
 * Record (little-endian), written with one write(2) and, when asked, fsynced:
 *   u32 magic "VTJR" | u32 payload bytes | u64 sequence number |
 *   u16 type | u16 0 | payload | u32 CRC-32 of everything before it.
 * Sequence numbers start at 1 and grow by one. Replay stops at the first
 * record that is short, has a bad magic, length, sequence number or CRC.
 * If no whole record (magic, length and CRC good) follows anywhere after it,
 * that is a torn tail (a write cut by a crash): it is discarded from the
 * file and logged with its offset and size. If whole records do follow, the
 * damage is in the middle (a flipped bit, a bad sector): cutting there would
 * lose finished work, so the journal is refused with -VT_ECORRUPT naming the
 * offset, and not one byte of it is changed. Never crashes the daemon.
 *
 * Workload: one record per step (56,000 per paper-density scan), each fsynced;
 * payloads are small JSON or binary blobs, at most JR_MAX_PAYLOAD bytes.
 * Not thread-safe: one writer (the sequencer), replay before use.
 */
#ifndef VT_JOURNAL_H
#define VT_JOURNAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"

#define JR_MAX_PAYLOAD (1u << 20)
#define JR_HEADER_BYTES 20u
#define JR_TRAILER_BYTES 4u

enum jr_type {
	JR_SCAN_BEGIN = 1,   /* JSON: scan id, plan name, total steps */
	JR_STEP_DONE = 2,    /* binary: u64 step id, u64 bytes written, u16 images, u8 the
			      * bracket entries shot (bit i: bracket_us[i]; 0 = all: the
			      * fixed mode and every record before adaptive exposure), u8 0 */
	JR_POSITION_DONE = 3,/* binary: u64 position index */
	JR_SCAN_END = 4,     /* JSON: final state ("done", "aborted") */
	JR_JOB_DONE = 5,     /* JSON: a fitting job result (worker pool) */
	JR_NOTE = 6,         /* JSON: anything else worth keeping (faults) */
};

struct journal;

/* Called once per valid record during replay; payload borrowed for the call. */
typedef void (*jr_replay_fn)(void *user, uint64_t seq, enum jr_type type,
			     const void *payload, size_t len);

struct jr_replay_info {
	uint64_t records;       /* valid records replayed */
	uint64_t valid_bytes;   /* file size kept */
	uint64_t discarded_bytes; /* torn tail removed */
	/* damage in the middle (the replay is refused): where, and the whole records after it */
	uint64_t damaged_at, next_valid_at, records_after;
	/* a whole record out of order at damaged_at (missing, repeated or spliced
	 * records): its sequence number; 0 otherwise */
	uint64_t out_of_order_seq;
};

/*
 * Open (creating if absent, mode 0644) and replay the journal at path,
 * calling fn (may be NULL) per valid record; a torn tail is truncated
 * away and logged. On success *out is the open journal (free with
 * jr_close) positioned after the last valid record. Damage with whole
 * records after it: -VT_ECORRUPT, err names the offset, the file is
 * untouched and *out NULL (fn has seen the records before the damage).
 */
int jr_open(const char *path, jr_replay_fn fn, void *user, struct journal **out,
	    struct jr_replay_info *info, struct vt_err *err);

/*
 * Replay path read-only (nothing is truncated or created): for listing scans
 * while another thread may be appending. A torn tail just ends the replay;
 * damage in the middle is -VT_ECORRUPT as in jr_open.
 */
int jr_scan(const char *path, jr_replay_fn fn, void *user, struct jr_replay_info *info,
	    struct vt_err *err);

/*
 * Append one record; with sync it is fsynced before returning (a finished
 * step). A failed or short write is cut back so the file never keeps a torn
 * record; the code is returned and err names the file.
 */
int jr_append(struct journal *j, enum jr_type type, const void *payload, size_t len,
	      bool sync, struct vt_err *err);

/* fsync what was appended without sync. */
int jr_sync(struct journal *j, struct vt_err *err);

/* Sequence number the next record gets. */
uint64_t jr_next_seq(const struct journal *j);

/* Close (NULL is fine). */
void jr_close(struct journal *j);

/* Helpers for the fixed binary payloads (little-endian). */
void jr_put_u64(unsigned char *p, uint64_t v);
uint64_t jr_get_u64(const unsigned char *p);

#endif
