#!/usr/bin/env bash
# cli-doc.sh SPINEREG CLI.md [--check]
# Regenerates the --help part of docs/cli.md (everything before "## File
# formats", which points to docs/formats.md) from the binary's own help texts; with --check, writes nothing and
# fails when the file is stale (the CTest test SpineReg.Docs.CLIReferenceIsCurrent).
set -euo pipefail
spinereg=$1 doc=$2 mode=${3:-}
generated=$(mktemp)
trap 'rm -f "$generated" "$generated.new"' EXIT
{
  echo "# CLI reference"
  echo
  echo "The program's own \`--help\` text (regenerate with"
  echo "\`Utilities/cli-doc.sh build/bin/spinereg docs/cli.md\`; a CTest test fails when it is stale)."
  echo "The files the commands read and write: [formats.md](formats.md)."
  echo
  echo '```text'
  "$spinereg" --help
  echo '```'
  # evaluate's modes are subcommands, each with a help of its own.
  for c in phantom drr convert geometry register-xray register-us register-gaussian evaluate \
    "evaluate xray" "evaluate us" "evaluate groupwise" "evaluate gaussian" demo; do
    echo
    echo "<details><summary><code>spinereg $c --help</code></summary>"
    echo
    echo '```text'
    # shellcheck disable=SC2086 # "evaluate xray" is two words
    "$spinereg" $c --help
    echo '```'
    echo
    echo "</details>"
  done
  echo
} >"$generated"
# The hand-written rest of the file (the formats) stays as it is.
sed -n '/^## File formats/,$p' "$doc" >>"$generated"
if [ "$mode" = "--check" ]; then
  if ! diff -q "$generated" "$doc" >/dev/null; then
    echo "docs/cli.md is stale: run Utilities/cli-doc.sh build/bin/spinereg docs/cli.md"
    diff "$doc" "$generated" | head -40
    exit 1
  fi
  echo "docs/cli.md matches the binary's --help"
else
  cp "$generated" "$doc.new" && mv "$doc.new" "$doc"
fi
