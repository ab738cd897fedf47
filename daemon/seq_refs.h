/*
 * seq_refs — the alpha references of calibration runs (scan.calibrate):
 * what they depend on, their index references.json, and the check that a
 * scan's plan and rig match them.
 */
#ifndef VT_SEQ_REFS_H
#define VT_SEQ_REFS_H

#include "daemon/seq_private.h"

int seq_write_refs_index(struct sequencer *s, struct vt_err *err);
int seq_check_refs(struct sequencer *s, struct vt_err *err);
bool seq_calib_resumable(struct sequencer *s, const char *plan_path, const char *rig_path,
			    char *id, size_t id_size);

#endif
