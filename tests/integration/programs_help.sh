#!/bin/sh
# Every program answers --help on stdout with exit 0 (issue 13), and the
# README's program table lists every program.
T_NAME=programs_help
BUILD=${BUILD:-build}
failures=0
for p in "$BUILD"/bin/*; do
    n=$(basename "$p")
    out=$("$p" --help 2>/dev/null); rc=$?
    if [ $rc -eq 0 ] && [ -n "$out" ]; then echo "ok $T_NAME/$n"
    else echo "FAIL $T_NAME/$n: --help exit $rc, ${#out} bytes on stdout"; failures=$((failures + 1)); fi
    if grep -q "^| \`$n\`" README.md; then echo "ok $T_NAME/${n}_in_readme"
    else echo "FAIL $T_NAME/${n}_in_readme: not in the README's program table"; failures=$((failures + 1)); fi
done
[ $failures -eq 0 ]
