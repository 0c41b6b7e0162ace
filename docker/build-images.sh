#!/usr/bin/env bash
# Build the octofarm container images without pulling anything: no base image,
# no registry. Each image is `FROM scratch` plus a staged root file system:
#
#   /usr/local/bin/octofarm or octofarm-worker   the release binary, as built here
#   /lib64/ld-linux-x86-64.so.2, libc, libm, libgcc_s ...   what `ldd` says it loads
#   libnss_files, libnss_dns, libresolv   glibc's name-service modules, so getaddrinfo
#                                         resolves compose service names (Docker's DNS)
#   /etc/nsswitch.conf, /etc/passwd, /etc/group, /tmp
#
# Docker itself provides /etc/hosts, /etc/hostname and /etc/resolv.conf at run time.
#
# Usage: docker/build-images.sh [--bin-dir DIR] [--tag TAG] [--quiet]
#   --bin-dir DIR  use the binaries already in DIR (e.g. target/release after
#                  `cargo test --release`) instead of running `cargo build --release`
#   --tag TAG      image tag (default: latest); the images are octofarm-master:TAG
#                  and octofarm-worker:TAG
#   --quiet        print only the image ids
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"
bin_dir="${OCTOFARM_BIN_DIR:-}"
tag="${OCTOFARM_IMAGE_TAG:-latest}"
quiet=()

while [ $# -gt 0 ]; do
    case "$1" in
        --bin-dir) bin_dir="$2"; shift 2 ;;
        --tag) tag="$2"; shift 2 ;;
        --quiet|-q) quiet=(--quiet); shift ;;
        -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "build-images.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

if ! docker info >/dev/null 2>&1; then
    echo "build-images.sh: no Docker engine answers (docker info failed)" >&2
    exit 1
fi

if [ -z "$bin_dir" ]; then
    (cd "$repo" && cargo build --release -p octofarm-cli -p octofarm-worker --bins)
    bin_dir="${CARGO_TARGET_DIR:-$repo/target}/release"
fi
for b in octofarm octofarm-worker; do
    if [ ! -x "$bin_dir/$b" ]; then
        echo "build-images.sh: $bin_dir/$b is missing (build it with cargo build --release)" >&2
        exit 1
    fi
done

stage="$(mktemp -d "${TMPDIR:-/tmp}/octofarm-images.XXXXXX")"
trap 'rm -rf "$stage"' EXIT

# Copy a file into the root file system at the same path, following symlinks.
put() {
    local root="$1" src="$2" dst="${3:-$2}"
    mkdir -p "$root$(dirname "$dst")"
    cp -L "$src" "$root$dst"
}

# Stage one image's context: rootfs/ with the binary and what it needs, the Dockerfile.
stage_image() {
    local name="$1" bin="$2" ctx="$stage/$1"
    local root="$ctx/rootfs"
    mkdir -p "$root/usr/local/bin" "$root/etc" "$ctx/data"
    install -m 0755 "$bin_dir/$bin" "$root/usr/local/bin/$bin"

    # Shared libraries and the dynamic loader, exactly as ldd lists them.
    local libc=""
    while read -r lib; do
        put "$root" "$lib"
        case "$lib" in */libc.so.*) libc="$lib" ;; esac
    done < <(ldd "$bin_dir/$bin" | awk '
        $2 == "=>" && $3 ~ /^\// { print $3; next }
        $1 ~ /^\// { print $1 }')
    if [ -z "$libc" ]; then
        echo "build-images.sh: ldd lists no libc for $bin (a static binary needs none of this)" >&2
    else
        # getaddrinfo loads these through NSS at run time (ldd cannot see them). Since
        # glibc 2.34 files and dns are built into libc; older ones need the modules.
        local libdir
        libdir="$(dirname "$libc")"
        for m in libnss_files.so.2 libnss_dns.so.2 libresolv.so.2; do
            if [ -e "$libdir/$m" ]; then put "$root" "$libdir/$m"; fi
        done
    fi

    cat > "$root/etc/nsswitch.conf" <<'EOF'
passwd: files
group:  files
hosts:  files dns
EOF
    printf 'root:x:0:0:root:/:/nonexistent\nnobody:x:65534:65534:nobody:/nonexistent:/nonexistent\n' \
        > "$root/etc/passwd"
    printf 'root:x:0:\nnogroup:x:65534:\n' > "$root/etc/group"
    mkdir -p "$root/tmp"
    chmod 1777 "$root/tmp"
    cp "$repo/docker/$name.Dockerfile" "$ctx/Dockerfile"

    local revision
    revision="$(git -C "$repo" rev-parse --short HEAD 2>/dev/null || echo unknown)"
    docker build "${quiet[@]}" \
        --label "org.opencontainers.image.title=octofarm-$name" \
        --label "org.opencontainers.image.revision=$revision" \
        -t "octofarm-$name:$tag" "$ctx"
}

stage_image master octofarm
stage_image worker octofarm-worker
if [ ${#quiet[@]} -eq 0 ]; then
    echo "built octofarm-master:$tag and octofarm-worker:$tag from $bin_dir"
fi
