# Shared by the pelt-cli end-to-end tests: a scratch folder, pass/fail counting, exit-code checks.
# Source it after setting nothing; it defines $tmp, ok, bad, expect_rc and finish.
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
fails=0; passes=0
ok() { passes=$((passes + 1)); }
bad() { echo "FAIL: $*"; fails=$((fails + 1)); }
expect_rc() {  # expect_rc WANT DESCRIPTION -- command...
  local want=$1 what=$2; shift 3
  "$@" >"$tmp/out" 2>"$tmp/err"; local rc=$?
  if [ "$rc" -eq "$want" ]; then ok; else bad "$what: exit $rc, wanted $want"; cat "$tmp/err"; fi
}
finish() { echo "$passes passed, $fails failed"; [ "$fails" -eq 0 ]; }
replace_entry() {  # replace_entry SRC.pelt DST.pelt ENTRY FILE: a copy of the zip SRC with ENTRY's bytes those of FILE
  python3 - "$1" "$2" "$3" "$4" <<'PY'
import sys, zipfile
src, dst, entry, new = sys.argv[1:5]
with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
    for info in a.infolist():
        b.writestr(info, open(new, "rb").read() if info.filename == entry else a.read(info.filename))
PY
}
