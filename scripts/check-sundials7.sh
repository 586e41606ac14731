#!/bin/sh
# Builds tailbeat against SUNDIALS 7 and runs the test suite with it, on a
# machine that has SUNDIALS 6 (Debian bookworm). Not part of `make test`: it
# downloads Debian trixie's libsundials-dev (7.1.x, static libraries included)
# and bookworm's Open MPI headers into a scratch directory, because Debian
# builds SUNDIALS 7 with MPI enabled and its headers include <mpi.h>.
# tailbeat passes SUN_COMM_NULL, so no MPI call is ever made: the MPI symbols
# the static libraries refer to are satisfied by stubs that abort if called.
#
#   sh scripts/check-sundials7.sh [--fast]     (from the repository root)
set -eu
W=${TMPDIR:-/tmp}/tailbeat-sundials7
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
mkdir -p "$W/debs" "$W/root" "$W/prefix/lib"

if [ ! -e "$W/prefix/lib/libmpistub.a" ]; then # (made last)
  echo "sundials7: fetching trixie's package index" >&2
  curl -fsS -o "$W/Packages.xz" "$MIRROR/dists/trixie/main/binary-amd64/Packages.xz"
  for p in libsundials-dev; do
    f=$(xz -dc "$W/Packages.xz" | awk -v p="$p" '/^Package: /{q=$2} /^Filename: /{if (q==p) print $2}')
    [ -n "$f" ] || { echo "sundials7: $p not in trixie's index" >&2; exit 1; }
    echo "sundials7: $f" >&2
    curl -fsS -o "$W/debs/$(basename "$f")" "$MIRROR/$f"
  done
  (cd "$W/debs" && apt-get download libopenmpi-dev >/dev/null 2>&1) ||
    { echo "sundials7: could not download libopenmpi-dev (for <mpi.h>)" >&2; exit 1; }
  for d in "$W"/debs/*.deb; do dpkg-deb -x "$d" "$W/root"; done
  ln -sfn "$W/root/usr/include" "$W/prefix/include"
  for l in cvodes arkode nvecserial core; do
    ln -sf "$W/root/usr/lib/x86_64-linux-gnu/libsundials_$l.a" "$W/prefix/lib/"
  done
  # Stubs for the MPI symbols of libsundials_core.a.
  syms=$(nm "$W/prefix/lib/libsundials_core.a" | awk '$1=="U" && $2 ~ /^(MPI_|ompi_)/ {print $2}' | sort -u)
  {
    echo '#include <stdio.h>'
    echo '#include <stdlib.h>'
    for s in $syms; do
      case $s in
        MPI_*) printf 'int %s(void);\nint %s(void) { fputs("MPI stub %s called (no MPI here)", stderr); abort(); }\n' "$s" "$s" "$s" ;;
        *) printf 'char %s[1024];\n' "$s" ;;
      esac
    done
  } > "$W/mpistub.c"
  cc -c "$W/mpistub.c" -o "$W/mpistub.o"
  ar rcs "$W/prefix/lib/libmpistub.a" "$W/mpistub.o"
fi

MPIINC=$(dirname "$(find "$W/root" -path '*openmpi/include/mpi.h' | head -1)")
grep -h '#define SUNDIALS_VERSION ' "$W/prefix/include/sundials/sundials_config.h" >&2
make -j2 BUILD=build/sundials7 \
  SUN_CPPFLAGS="-I$W/prefix/include -I$MPIINC" \
  SUN_LIBS="-L$W/prefix/lib -lsundials_cvodes -lsundials_arkode -lsundials_nvecserial -lsundials_core -lmpistub" \
  all build/sundials7/tailbeat-tests
TB_BIN="$(pwd)/build/sundials7/tailbeat" build/sundials7/tailbeat-tests "$@"
