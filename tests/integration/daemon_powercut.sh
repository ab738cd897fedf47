#!/bin/sh
# Power cuts (issue 17): daemon_crashpoints with every kill a power cut —
# what was written but not made durable by an fsync (files' data, folders'
# names: tests/powercut/powercut.h) is undone before the restart; the final
# references and captures must still be byte-identical to an uninterrupted
# run's. Any ordering bug in DESIGN §7's file -> rename -> journal chain
# (a record journalled before its files are durable, a rename not synced
# before the journal says done) fails it.
T_NAME=daemon_powercut VT_POWERCUT=1
export T_NAME VT_POWERCUT
. tests/integration/daemon_crashpoints.sh
