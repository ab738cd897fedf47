/*
 * seq_start — starting a run: a new scan, a resumed one (its journal
 * replayed, its plan and rig checked against the digests it began with),
 * or a calibration run; seq_resume_unfinished on daemon start.
 */
#ifndef VT_SEQ_START_H
#define VT_SEQ_START_H

#include "daemon/seq_private.h"

int seq_copy_file(const char *from, const char *to, struct vt_err *err);

#endif
