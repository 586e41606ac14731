#!/bin/bash
# make fresh-check: proves the set-up on a fresh machine. Builds a minimal
# Debian root (debootstrap, variant minbase, plus make, git and
# ca-certificates only) from the mirror in this machine's apt sources, clones
# this repository's current commit into it, and runs `make demo` and then
# `make test` there as root (chroot), timing each. Exit status 0 when both
# pass, 1 when one fails, 2 when the check itself cannot run.
#
# usage: scripts/fresh-check.sh        (as root; not part of `make test`)
# environment:
#   TB_FRESH_DIR      scratch and cache directory (default /var/tmp/tailbeat-fresh)
#   TB_FRESH_SUITE    Debian suite (default: this machine's, else bookworm)
#   TB_FRESH_MIRROR   Debian mirror (default: the first one in /etc/apt/sources.list*)
#   TB_FRESH_REFRESH  1: rebuild the cached base root
#   TB_FRESH_KEEP     1: keep the root afterwards (it is always kept on failure)
# The debootstrapped base root is cached as a tarball in TB_FRESH_DIR, so a
# re-run skips debootstrap; every run unpacks it afresh (nothing from an
# earlier run is reused). Uncommitted changes are not part of the check.
# ../shared (the real data the tests read as ../shared/real) is mounted
# read-only beside the clone when it exists. Nothing is left mounted.
set -eu
set -o pipefail
INCLUDE=make,git,ca-certificates
say() { printf 'fresh-check: %s\n' "$*" >&2; }
die() { say "$*"; exit 2; }

[ "$(id -u)" = 0 ] || die "needs root (debootstrap, chroot, mount): run: sudo make fresh-check"
if ! command -v debootstrap >/dev/null 2>&1; then
  say "installing debootstrap (Debian package)"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap </dev/null >&2 ||
    { DEBIAN_FRONTEND=noninteractive apt-get update -qq </dev/null &&
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap </dev/null >&2; } ||
    die "could not install debootstrap; run: apt-get update && apt-get install -y debootstrap"
fi

repo=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel) || die "not inside a git repository"
commit=$(git -C "$repo" rev-parse HEAD)
[ -z "$(git -C "$repo" status --porcelain --untracked-files=no)" ] ||
  say "note: $repo has uncommitted changes; the check runs commit ${commit:0:12} without them"
shared=$(cd "$repo/.." && pwd)/shared

# --- the Debian mirror and suite, from this machine's apt sources ----------
# Prints "URI SUITE" for every enabled `deb` entry with component main, from
# one-line (.list) and deb822 (.sources) files.
apt_entries() {
  local f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -r "$f" ] || continue
    awk '$1 == "deb" { i = 2; if ($2 ~ /^\[/) { while (i <= NF && $i !~ /\]$/) i++; i++ }
                       uri = $i; suite = $(i + 1); main = 0
                       for (k = i + 2; k <= NF; k++) if ($k == "main") main = 1
                       if (main) print uri, suite }' "$f"
  done
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -r "$f" ] || continue
    awk 'function flush(  i, j, nu, ns, u, s) {
           if (types ~ /(^| )deb( |$)/ && comps ~ /(^| )main( |$)/ && enabled !~ /^(no|false)$/) {
             nu = split(uris, u, " "); ns = split(suites, s, " ")
             for (i = 1; i <= nu; i++) for (j = 1; j <= ns; j++) print u[i], s[j] }
           types = uris = suites = comps = enabled = "" }
         /^[ \t]*#/ { next }
         /^[ \t]*$/ { flush(); next }
         { key = tolower($1); sub(/:$/, "", key); $1 = ""; sub(/^ +/, "")
           if (key == "types") types = $0; else if (key == "uris") uris = $0
           else if (key == "suites") suites = $0; else if (key == "components") comps = $0
           else if (key == "enabled") enabled = tolower($0) }
         END { flush() }' "$f"
  done
}
entries=$(apt_entries)
host_suite=$(. /etc/os-release 2>/dev/null && [ "${ID:-}" = debian ] && echo "${VERSION_CODENAME:-}" || true)
suite=${TB_FRESH_SUITE:-${host_suite:-bookworm}}
mirror=${TB_FRESH_MIRROR:-$(printf '%s\n' "$entries" | awk -v s="$suite" '$2 == s { print $1; exit }')}
[ -n "$mirror" ] || die "no Debian mirror for $suite in /etc/apt/sources.list*; set TB_FRESH_MIRROR=http://deb.debian.org/debian"
security=$(printf '%s\n' "$entries" | awk -v s="$suite-security" '$2 == s { print $1; exit }')
updates=$(printf '%s\n' "$entries" | awk -v s="$suite-updates" '$2 == s { print $1; exit }')
arch=$(dpkg --print-architecture)

# --- scratch space, and the clean-up that runs whatever happens -------------
dir=${TB_FRESH_DIR:-/var/tmp/tailbeat-fresh}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
exec 9>"$dir/lock"
flock -n 9 || die "another fresh-check is running in $dir"
key=$(printf '%s %s %s %s\n' "$suite" "$arch" "$mirror" "$INCLUDE" | sha1sum | cut -c1-10)
base=$dir/base-$suite-$arch-$key.tar
root=$dir/root
log=$dir/fresh-check.log

mounts_under() { awk -v r="$1" '$2 == r || index($2, r "/") == 1 { print $2 }' /proc/self/mounts; }
unmount_all() {
  local m try
  for try in 1 2 3; do
    [ -z "$(mounts_under "$root")" ] && return 0
    for m in $(mounts_under "$root" | sort -r); do umount -R "$m" 2>/dev/null || true; done
  done
  for m in $(mounts_under "$root" | sort -r); do umount -l "$m" 2>/dev/null || true; done
  [ -z "$(mounts_under "$root")" ] || { say "could not unmount: $(mounts_under "$root" | tr '\n' ' ')"; return 1; }
}
remove_root() {
  [ -e "$root" ] || return 0
  unmount_all || die "refusing to remove $root while something is mounted under it"
  rm -rf --one-file-system "$root"
}
cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  unmount_all || rc=2
  if [ "$rc" = 0 ] && [ "${TB_FRESH_KEEP:-0}" != 1 ]; then remove_root
  elif [ -e "$root" ]; then say "the root is kept for inspection: $root (removed by the next run)"; fi
  exit "$rc"
}
trap cleanup EXIT
trap 'say "interrupted"; exit 2' INT TERM

now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.0f", b - a }'; }

# --- the base root (cached) and a pristine copy of it -----------------------
remove_root
t0=$(now)
if [ ! -s "$base" ] || [ "${TB_FRESH_REFRESH:-0}" = 1 ]; then
  say "debootstrap --variant=minbase --include=$INCLUDE $suite from $mirror (a few minutes)"
  mkdir -p "$root"
  debootstrap --variant=minbase --include="$INCLUDE" --arch="$arch" "$suite" "$root" "$mirror" >"$dir/debootstrap.log" 2>&1 ||
    { tail -20 "$dir/debootstrap.log" >&2; die "debootstrap failed (log: $dir/debootstrap.log)"; }
  rm -f "$root"/var/cache/apt/archives/*.deb
  tar -C "$root" --numeric-owner -cpf "$base.tmp.$$" . && mv "$base.tmp.$$" "$base"
  how="built by debootstrap"
else
  mkdir -p "$root"
  tar -C "$root" --numeric-owner -xpf "$base"
  how="unpacked from the cache $base"
fi
t_base=$(secs "$t0" "$(now)")
say "base root: $how in ${t_base} s"

# apt sources of a fresh machine: the suite, its updates and security.
{
  echo "deb $mirror $suite main"
  [ -z "$updates" ] || echo "deb $updates $suite-updates main"
  [ -z "$security" ] || echo "deb $security $suite-security main"
} >"$root/etc/apt/sources.list"
cp -L /etc/resolv.conf "$root/etc/resolv.conf"
# No daemons start inside a chroot (the usual policy-rc.d).
printf '#!/bin/sh\nexit 101\n' >"$root/usr/sbin/policy-rc.d"
chmod 755 "$root/usr/sbin/policy-rc.d"

mount -t proc proc "$root/proc"
mount --rbind /dev "$root/dev" && mount --make-rslave "$root/dev"
mount --rbind /sys "$root/sys" && mount --make-rslave "$root/sys"

mkdir -p "$root/work"
git clone --quiet --no-hardlinks "$repo" "$root/work/tailbeat"
git -C "$root/work/tailbeat" checkout --quiet --detach "$commit"
if [ -d "$shared" ]; then
  mkdir -p "$root/work/shared"
  mount --bind "$shared" "$root/work/shared"
  mount -o remount,bind,ro "$root/work/shared" || die "could not make $root/work/shared read-only"
  say "../shared: $shared, mounted read-only"
else
  say "../shared: none beside $repo (the tests that read real data skip)"
fi

# --- the two commands, as root, in the fresh root ---------------------------
: >"$log"
run_in_root() {
  chroot "$root" /usr/bin/env -i HOME=/root LANG=C.UTF-8 TERM=dumb \
    PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    /bin/sh -c "cd /work/tailbeat && $1" </dev/null 2>&1 | tee -a "$log"
}
results=""
status=0
for cmd in "make demo" "make test"; do
  say "== $cmd (in the fresh root; log: $log)"
  t0=$(now)
  if run_in_root "$cmd"; then r=ok; else r=FAILED; status=1; fi
  t=$(secs "$t0" "$(now)")
  say "$cmd: $r in $t s"
  results="$results$(printf '  %-10s %-7s %5d s (%d min %02d s)' "$cmd" "$r" "$t" $((t / 60)) $((t % 60)))"$'\n'
  [ "$r" = ok ] || break
done

{
  echo
  echo "fresh-check: Debian $suite ($arch) minbase + $INCLUDE from $mirror, as root"
  echo "  commit     $commit"
  printf '  base root  %5d s (%s)\n' "$t_base" "$how"
  printf '%s' "$results"
  echo "fresh-check: $([ "$status" = 0 ] && echo PASS || echo FAIL) ($(date -u '+%Y-%m-%d %H:%M UTC'); log: $log)"
} | tee -a "$log" >&2
exit "$status"
