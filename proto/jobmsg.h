/*
 * jobmsg — the messages between scannerd's worker supervisor (daemon/supervisor.h)
 * and a fitting worker (workers/job.h), one message per SOCK_SEQPACKET
 * datagram on the worker's own socketpair. Format: proto/jobmsg.md.
 *
 * Three messages: HELLO (worker -> daemon, once, when the worker is ready),
 * JOB (daemon -> worker: stage name, capture-set folder, fit folder, threads)
 * and RESULT (worker -> daemon: status code, elapsed time, error message).
 * Every message is versioned and at most JM_MAX_BYTES; jm_decode() checks
 * everything (magic, version, type, lengths, field tags, duplicates, string
 * contents, required fields) and names the fault, so a malformed message gets
 * an error, never a crash. Pure functions, no I/O, no allocation.
 */
#ifndef VT_JOBMSG_H
#define VT_JOBMSG_H

#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"

#define JM_MAGIC 0x4d4a5456u   /* "VTJM" little-endian */
#define JM_VERSION 1
#define JM_HEADER_BYTES 20u
#define JM_MAX_BYTES 4096u     /* whole message, header included */
#define JM_MAX_STAGE 32        /* stage name incl. NUL: [a-z0-9-]{1,31} */
#define JM_MAX_PATH 1024       /* a folder path incl. NUL */
#define JM_MAX_MESSAGE 1024    /* result message incl. NUL */

enum jm_type { JM_HELLO = 1, JM_JOB = 2, JM_RESULT = 3 };

struct jm_msg {
	enum jm_type type;
	uint64_t job_id;                /* JOB, RESULT: >= 1; HELLO: 0 */
	/* HELLO */
	uint32_t pid;                   /* the worker's pid */
	/* JOB */
	char stage[JM_MAX_STAGE];       /* stage name (workers/job.h table) */
	char input[JM_MAX_PATH];        /* capture-set folder */
	char output[JM_MAX_PATH];       /* fit folder (created if absent) */
	uint32_t threads;               /* threads the stage may use, 1..256 */
	/* RESULT */
	int32_t status;                 /* 0 or a negative vitrine code (lib/error.h) */
	uint64_t elapsed_us;            /* the stage's wall time, us */
	char message[JM_MAX_MESSAGE];   /* "" on success, else what failed: where */
};

/* Name of a type ("hello", "job", "result", "?"). */
const char *jm_type_name(enum jm_type t);

/*
 * Encode m into buf (cap bytes); *len gets the size. Errors (-VT_ERANGE, with
 * a message): strings too long or invalid, job id 0, threads out of range,
 * cap too small. Never writes past cap.
 */
int jm_encode(const struct jm_msg *m, unsigned char *buf, size_t cap, size_t *len,
	      struct vt_err *err);

/*
 * Decode and validate len bytes. On error (-VT_EFORMAT, message names the
 * field and why) m->type and m->job_id hold what the header said if it was
 * readable (0 otherwise), so the receiver can answer that job.
 */
int jm_decode(const unsigned char *buf, size_t len, struct jm_msg *m, struct vt_err *err);

#endif
