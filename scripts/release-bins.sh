# Sourced by the synth-to-real scripts: `release_bins ROOT NAME...` sets `bin` to the release
# binaries' folder ($FACECAP_BIN or ROOT/target/release) and builds the named ones it lacks.
release_bins() {
  local root="$1" b
  shift
  bin="${FACECAP_BIN:-$root/target/release}"
  for b in "$@"; do
    [ -x "$bin/$b" ] || (cd "$root" && cargo build --release -p facecap-cli --bin "$b")
  done
}
