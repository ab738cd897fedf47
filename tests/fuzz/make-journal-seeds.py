#!/usr/bin/env python3
"""Write the journal seeds of tests/fuzz/corpus/journal/ (format: daemon/journal.h).

    python3 tests/fuzz/make-journal-seeds.py tests/fuzz/corpus/journal
"""
import json
import os
import struct
import sys
import zlib


def rec(seq, typ, payload):
    h = struct.pack('<4sIQHH', b'VTJR', len(payload), seq, typ, 0)
    return h + payload + struct.pack('<I', zlib.crc32(h + payload) & 0xffffffff)


def main(out):
    begin = json.dumps({"scan_id": "20261223-demo", "plan": "demo", "total_steps": 6})
    recs = [rec(1, 1, begin.encode())]
    for i in range(5):
        recs.append(rec(len(recs) + 1, 2, struct.pack('<QQI', i, 1000 + i, 3)))
    recs.append(rec(len(recs) + 1, 3, struct.pack('<Q', 0)))
    recs.append(rec(len(recs) + 1, 5, b'{"job":"alpha","pos":0,"cam":1,"rc":0}'))
    recs.append(rec(len(recs) + 1, 6, b'{"fault":"camera VT1 timeout"}'))
    recs.append(rec(len(recs) + 1, 4, b'{"state":"done"}'))
    whole = b''.join(recs)
    mid = bytearray(whole)
    mid[len(recs[0]) + 30] ^= 0x10
    seeds = {
        'scan-done': whole,
        'torn-tail': whole[:-7],
        'flipped-middle': bytes(mid),
        'header-only': recs[0][:20],
        'empty': b'',
        'gap-then-records': whole[:len(recs[0])] + b'\0' * 13 + b''.join(recs[1:]),
    }
    os.makedirs(out, exist_ok=True)
    for name, data in seeds.items():
        with open(os.path.join(out, name), 'wb') as f:
            f.write(data)


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else 'tests/fuzz/corpus/journal')
