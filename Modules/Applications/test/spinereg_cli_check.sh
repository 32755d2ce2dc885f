#!/usr/bin/env bash
# Runs one spinereg command and checks how it ends.
#   spinereg_cli_check.sh ok   OUTFILE -- spinereg args...    exit 0 and OUTFILE exists
#   spinereg_cli_check.sh fail OUTFILE -- spinereg args...    exit != 0, exactly one line on stderr,
#                                                              starting "spinereg", and no OUTFILE
# OUTFILE may be "-" for none.
set -u
mode=$1; out=$2; shift 2; [ "$1" = "--" ] && shift
err=$(mktemp)
[ "$out" != "-" ] && rm -rf "$out"
# In the background to know its process id: temporary names carry it
# (".name.tmp<pid>_<n>"), and other tests write their own beside ours.
"$@" >/dev/null 2>"$err" &
pid=$!
wait $pid
rc=$?
lines=$(grep -v '^spinereg [a-z-]*: .* [0-9]*%$' "$err" | grep -c .)
if [ "$mode" = ok ]; then
  if [ $rc -ne 0 ]; then echo "FAIL: expected success, got exit $rc: $(cat "$err")"; exit 1; fi
  if [ "$out" != "-" ] && [ ! -e "$out" ]; then echo "FAIL: $out was not written"; exit 1; fi
  echo "ok: $*"; exit 0
fi
if [ $rc -eq 0 ]; then echo "FAIL: expected an error, got exit 0"; exit 1; fi
if [ $rc -ge 128 ]; then echo "FAIL: crashed (exit $rc): $(cat "$err")"; exit 1; fi
if [ "$lines" -ne 1 ]; then echo "FAIL: expected one error line, got $lines:"; cat "$err"; exit 1; fi
if ! grep -q '^spinereg.*error: ' "$err"; then echo "FAIL: error line malformed: $(cat "$err")"; exit 1; fi
if [ "$out" != "-" ] && [ -e "$out" ]; then echo "FAIL: $out was written despite the error"; exit 1; fi
leftover=$(find "$(dirname "${out/#-/.}")" -maxdepth 1 -name ".*.tmp${pid}_*" 2>/dev/null | head -1)
if [ -n "$leftover" ]; then echo "FAIL: temporary file left behind: $leftover"; exit 1; fi
echo "ok (exit $rc): $(cat "$err")"
