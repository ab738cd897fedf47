/*
 * powercut — a power cut simulated under a folder tree, for the crash tests
 * (issue 17: "kill -9 keeps the page cache; a power cut does not").
 *
 * libvtpowercut.so is LD_PRELOADed into scannerd with VT_POWERCUT_ROOT (the
 * spool) and VT_POWERCUT_STATE (a folder of its own). For every file under
 * the root that the process changes, it keeps the file's *durable* content
 * in the state folder: its content when first opened for writing, then at
 * every fsync/fdatasync. For every folder under the root in which a name is
 * created, renamed or removed, it keeps the folder's durable listing: as
 * first seen, then at every fsync of the folder. The process is then killed
 * (lib/crashpoint.h), and `powercut_restore STATE` rewrites the tree as a
 * disk would hold it after the cut: every name not in its folder's durable
 * listing removed, every listed name given its file's durable content.
 * Writes, renames and unlinks since the last fsync of what they touched are
 * lost; nothing else. Folders themselves are never removed (mkdir is not
 * modelled). Only the process that loaded the library is traced (not its
 * forked workers). Not for production: a test tool.
 *
 * State folder: files/ID (a file's durable content), dirs/HASH (a folder's
 * durable listing: its path on the first line, then "name ID" lines), both
 * replaced by rename; ID is the trace's own number for an inode (inode
 * numbers are reused after unlink).
 */
#ifndef VT_POWERCUT_H
#define VT_POWERCUT_H

#define PC_ENV_ROOT "VT_POWERCUT_ROOT"
#define PC_ENV_STATE "VT_POWERCUT_STATE"

#endif
