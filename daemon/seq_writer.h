/*
 * seq_writer — the writer thread: each step handed over is HDR-merged and
 * written (uncommitted) while the rig works on the next, then queued for
 * the committer (daemon/commit.h); after a position's last step, its
 * viewpoints' captures.json (with the alpha references linked in).
 */
#ifndef VT_SEQ_WRITER_H
#define VT_SEQ_WRITER_H

#include "daemon/seq_private.h"

int seq_writer_submit(struct sequencer *s, const struct plan_step *st, bool capture, int set);
int seq_writer_flush(struct sequencer *s);
int seq_writer_start(struct sequencer *s);
void seq_writer_stop(struct sequencer *s);
int seq_checkpoint(struct sequencer *s);

#endif
