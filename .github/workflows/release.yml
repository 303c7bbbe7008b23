# Binary archives of the CLI on a version tag (v0.1.0): hdrtm with its man pages, shell
# completions, licences and third-party notices, attached to a GitHub release.
name: Release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: write

jobs:
  archive:
    name: archive (${{ matrix.target }})
    strategy:
      fail-fast: false
      matrix:
        include:
          - { os: ubuntu-latest, target: x86_64-unknown-linux-gnu }
          - { os: ubuntu-24.04-arm, target: aarch64-unknown-linux-gnu }
          - { os: macos-latest, target: aarch64-apple-darwin }
          - { os: macos-15-intel, target: x86_64-apple-darwin }
          - { os: windows-latest, target: x86_64-pc-windows-msvc }
    runs-on: ${{ matrix.os }}
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@stable
        with:
          targets: ${{ matrix.target }}
      - name: build
        run: cargo build --release --locked -p hdrtm-cli --target ${{ matrix.target }}
      - name: archive
        id: archive
        shell: bash
        env:
          TARGET: ${{ matrix.target }}
          REF_NAME: ${{ github.ref_name }}
        run: |
          name="hdrtm-${REF_NAME}-${TARGET}"
          mkdir -p "$name/man/man1" "$name/completions"
          exe=hdrtm; [[ $TARGET == *windows* ]] && exe=hdrtm.exe
          bin="target/$TARGET/release/$exe"
          cp "$bin" README.md CHANGELOG.md LICENSE-MIT LICENSE-APACHE THIRD-PARTY-NOTICES.md "$name/"
          "$bin" man --dir "$name/man/man1"
          "$bin" completions bash > "$name/completions/hdrtm.bash"
          "$bin" completions zsh > "$name/completions/_hdrtm"
          "$bin" completions fish > "$name/completions/hdrtm.fish"
          "$bin" completions powershell > "$name/completions/_hdrtm.ps1"
          if [[ $TARGET == *windows* ]]; then
            7z a "$name.zip" "$name" >/dev/null
            echo "file=$name.zip" >> "$GITHUB_OUTPUT"
          else
            tar czf "$name.tar.gz" "$name"
            echo "file=$name.tar.gz" >> "$GITHUB_OUTPUT"
          fi
      - uses: actions/upload-artifact@v4
        with:
          name: archive-${{ matrix.target }}
          path: ${{ steps.archive.outputs.file }}

  release:
    if: startsWith(github.ref, 'refs/tags/v')
    needs: archive
    runs-on: ubuntu-latest
    steps:
      - uses: actions/download-artifact@v4
        with:
          path: archives
          merge-multiple: true
      - name: checksums
        run: cd archives && sha256sum -- * > SHA256SUMS
      - uses: softprops/action-gh-release@v2
        with:
          files: archives/*
          generate_release_notes: true
