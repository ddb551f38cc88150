#!/usr/bin/env bash
# The Debian package end to end, on this machine (deploy/test.sh runs it after the release
# ctest; docs/deploy.md): `cpack -G DEB` in the release build directory, `dpkg -i`, the
# installed `alicebench-server --version` and `alicebench --help`, the installed units through
# tests/deploy/systemd_units_test.sh (systemd-analyze verify and calendar), the user and state
# directory of postinst, a reinstall that keeps an edited config (a conffile), then `dpkg -r`
# (the conffile and the user stay, as Debian does) and `dpkg --purge` (everything goes, also
# what postinst made). Any failed step fails the test. It changes the system, so it needs root:
# as another user it says that it was skipped and why and exits 0, the only case that does.
#
#   tests/deploy/package_test.sh [BUILD_DIR]      (default build/release, already built)
set -euo pipefail
cd "$(dirname "$0")/../.."
start=$SECONDS
build=${1:-build/release}

say() { echo "package_test: $*"; }
fail() {
  echo "package_test: FAIL: $*" >&2
  exit 1
}

if [ "$(id -u)" -ne 0 ]; then
  say "SKIPPED: not root (uid $(id -u)); it installs and purges the package with dpkg, which needs root (CI runs as root)"
  exit 0
fi
for tool in cpack dpkg dpkg-deb dpkg-query dpkg-shlibdeps systemd-analyze flock getent; do
  command -v "$tool" >/dev/null || fail "$tool is missing (deploy/install-deps.sh installs it)"
done
if [ ! -x "$build/server/alicebench-server" ] || [ ! -x "$build/client/alicebench" ]; then
  fail "$build has no alicebench-server and alicebench: build it first (deploy/build.sh)"
fi

# One package test at a time on a machine, and never over an install of someone else's.
mkdir -p /run/lock
exec 9>/run/lock/alicebench-package-test.lock
flock -n 9 || fail "another package_test holds /run/lock/alicebench-package-test.lock"
if state=$(dpkg-query -W -f='${Status}' alicebench 2>/dev/null) && [ -n "$state" ] &&
  [ "$state" != "unknown ok not-installed" ]; then
  fail "the package alicebench is on this machine already ($state): the test would replace and purge it; remove it first (dpkg --purge alicebench)"
fi
[ ! -e /etc/alicebench ] || fail "/etc/alicebench exists and belongs to no package: the test would purge it"
user_before=no
dir_before=no
getent passwd alicebench >/dev/null && user_before=yes
[ -e /var/lib/alicebench ] && dir_before=yes

installed=no
cleanup() {
  if [ "$installed" = yes ]; then
    echo "package_test: purging the package after a failure" >&2
    dpkg --purge alicebench >/dev/null 2>&1 || true
  fi
}
trap cleanup EXIT

# 1. Build the package.
rm -f "$build"/alicebench_*.deb
t=$SECONDS
(cd "$build" && cpack -G DEB) >"$build/package_test.cpack.log" 2>&1 ||
  { cat "$build/package_test.cpack.log" >&2; fail "cpack -G DEB failed"; }
debs=("$build"/alicebench_*.deb)
if [ ${#debs[@]} -ne 1 ] || [ ! -f "${debs[0]}" ]; then
  fail "expected one alicebench_*.deb in $build, got ${debs[*]}"
fi
deb=${debs[0]}
version=$(dpkg-deb -f "$deb" Version)
depends=$(dpkg-deb -f "$deb" Depends)
say "built $(basename "$deb") in $((SECONDS - t)) s; Depends: $depends"
[[ $depends == *libgrpc++* && $depends == *libc6* ]] ||
  fail "Depends lacks the shared libraries the binaries link (dpkg-shlibdeps did not run?)"
mapfile -t files < <(dpkg-deb -c "$deb" | awk '$1 !~ /^d/ {sub(/^\./, "", $6); print $6}')

# 2. Install it.
installed=yes
dpkg -i "$deb" </dev/null >/dev/null || fail "dpkg -i $deb failed"
[ "$(dpkg-query -W -f='${Status}' alicebench)" = "install ok installed" ] || fail "dpkg says the package is not installed"
for f in "${files[@]}"; do [ -e "$f" ] || fail "$f of the package is missing after dpkg -i"; done

# 3. The installed binaries.
server_version=$(/usr/bin/alicebench-server --version) || fail "alicebench-server --version failed"
[[ $server_version == "$version"* ]] || fail "alicebench-server --version says '$server_version', the package is $version"
/usr/bin/alicebench --help >"$build/package_test.help.txt" || fail "alicebench --help failed"
grep -q '^Usage:' "$build/package_test.help.txt" || fail "alicebench --help printed no usage"
worker_version=$(/usr/bin/alicebench-worker --version) || fail "alicebench-worker --version failed"
[ "$worker_version" = "$server_version" ] || fail "alicebench-worker --version says '$worker_version', the server '$server_version'"
say "installed: alicebench-server --version = $server_version; alicebench --help ok; alicebench-worker --version ok"

# 4. The installed units: verified, naming the installed paths, and not enabled.
bash tests/deploy/systemd_units_test.sh --installed /usr/lib/systemd/system /usr/bin ||
  fail "the installed units do not verify"
grep -qx 'ExecStart=/usr/bin/alicebench-server --config /etc/alicebench/server.toml' \
  /usr/lib/systemd/system/alicebench-server.service || fail "the installed server unit runs something else"
if find /etc/systemd/system -name 'alicebench*' 2>/dev/null | grep -q .; then
  fail "the package enabled units: $(find /etc/systemd/system -name 'alicebench*')"
fi

# 5. What postinst made, and the config as a conffile.
IFS=: read -r _ _ _ _ _ home shell < <(getent passwd alicebench) || fail "postinst made no user alicebench"
if [ "$home" != /var/lib/alicebench ] || [ "$shell" != /usr/sbin/nologin ]; then
  fail "the user alicebench has home $home and shell $shell"
fi
if [ "$dir_before" = no ] && [ "$(stat -c %U:%G /var/lib/alicebench)" != alicebench:alicebench ]; then
  fail "/var/lib/alicebench is owned by $(stat -c %U:%G /var/lib/alicebench)"
fi
cmp -s /etc/alicebench/server.toml deploy/server.example.toml || fail "/etc/alicebench/server.toml is not the example"
dpkg-query -W -f='${Conffiles}' alicebench | grep -q '^ /etc/alicebench/server.toml ' ||
  fail "/etc/alicebench/server.toml is not a conffile of the package"
echo "# edited by package_test" >>/etc/alicebench/server.toml
dpkg -i "$deb" </dev/null >/dev/null || fail "reinstalling $deb failed"
tail -n1 /etc/alicebench/server.toml | grep -qx '# edited by package_test' || fail "a reinstall replaced the edited config"
say "postinst: user alicebench (home /var/lib/alicebench, nologin); an edited conffile survives a reinstall"

# 6. Remove: the files go, the conffile and the user stay (until purge).
dpkg -r alicebench </dev/null >/dev/null || fail "dpkg -r failed"
for f in "${files[@]}"; do
  [ "$f" = /etc/alicebench/server.toml ] && continue
  [ ! -e "$f" ] || fail "$f is still there after dpkg -r"
done
[ -f /etc/alicebench/server.toml ] || fail "dpkg -r removed the conffile (only purge does)"
getent passwd alicebench >/dev/null || fail "dpkg -r removed the user (only purge does)"

# 7. Purge: nothing of the package or of postinst remains.
dpkg --purge alicebench </dev/null >/dev/null || fail "dpkg --purge failed"
installed=no
[ ! -e /etc/alicebench ] || fail "/etc/alicebench is still there after purge"
if [ "$user_before" = no ] && getent passwd alicebench >/dev/null; then fail "purge left the user alicebench"; fi
if [ "$user_before" = no ] && getent group alicebench >/dev/null; then fail "purge left the group alicebench"; fi
if [ "$dir_before" = no ] && [ -e /var/lib/alicebench ]; then fail "purge left /var/lib/alicebench"; fi
if dpkg-query -W -f='${Status}' alicebench 2>/dev/null | grep -q 'ok installed\|config-files'; then
  fail "dpkg still lists alicebench after purge"
fi
say "removed and purged: ${#files[@]} files, the conffile, the user, the group and /var/lib/alicebench are gone"
say "ok in $((SECONDS - start)) s"
