#!/usr/bin/env bash
# The portable kernel level on another target (aarch64), from an x86-64 machine:
#   scripts/aarch64-check.sh            cargo check of the kernel crates (autograd, ops) for aarch64
#   scripts/aarch64-check.sh --all      the whole workspace, every target
#   scripts/aarch64-check.sh --test     and autograd's GEMM tests run under qemu-aarch64 (as root: installs
#                                       the cross linker and qemu-user); the fixed products must give the
#                                       bits recorded on x86-64 (docs/kernels.md)
# Adds the aarch64 standard library with rustup when it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
target=aarch64-unknown-linux-gnu
rustup target list --installed | grep -qx "$target" || rustup target add "$target"
case "${1:-}" in
  --all) cargo check --release --workspace --all-targets --target "$target" ;;
  --test)
    command -v aarch64-linux-gnu-gcc > /dev/null && command -v qemu-aarch64 > /dev/null ||
      { apt-get update -qq && apt-get install -y -qq gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user > /dev/null; }
    CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc \
      CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu" \
      cargo test --release -p autograd --lib --target "$target" linalg ;;
  *) cargo check --release -p autograd -p ops --target "$target" ;;
esac
