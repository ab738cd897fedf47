/*
 * atomic_file — files that appear whole or not at all (DESIGN §3).
 *
 * The protocol: write "<path>.tmp", fsync it, rename over <path>, fsync the
 * folder. A crash at any point leaves either the old file or the new one under
 * <path>, plus at most a stale .tmp that readers never look at.
 * Use af_write() for a buffer, or write af_tmp_path() yourself (e.g. with
 * OpenEXR) and finish with af_commit(); af_abort() removes the temp file.
 * A group of files can be committed together with the same guarantees:
 * af_sync_file() every temp file, rename each, then af_sync_dir() each
 * folder once (daemon/sequencer.c does this for a batch of scan steps).
 */
#ifndef VT_ATOMIC_FILE_H
#define VT_ATOMIC_FILE_H

#include <stddef.h>

#include "lib/error.h"

/* "<path>.tmp" into buf (size >= strlen(path) + 5); -ENAMETOOLONG if it does not fit. */
int af_tmp_path(const char *path, char *buf, size_t size);
/* fsync tmp, rename it to path, fsync path's folder. */
int af_commit(const char *tmp, const char *path, struct vt_err *err);
/* Remove a temp file left by a failed write (errors ignored). */
void af_abort(const char *tmp);
/* Write len bytes atomically to path. */
int af_write(const char *path, const void *buf, size_t len, struct vt_err *err);
/* fsync the file at path (open, fsync, close). */
int af_sync_file(const char *path, struct vt_err *err);
/* fsync the folder holding path (after a rename or unlink in it). */
int af_sync_dir(const char *path, struct vt_err *err);
/*
 * mkdir -p with mode 0755 (less the umask); existing folders are fine. Each
 * folder created is made durable in its parent (fsync) before the next.
 */
int af_mkdirs(const char *path, struct vt_err *err);

#endif
