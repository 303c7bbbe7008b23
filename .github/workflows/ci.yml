# Tests on every push and pull request: Linux, macOS and Windows, with stable Rust and the
# declared minimum (rust-version in Cargo.toml). `.ci/run` (scripts/test.sh) stays the full
# check, with the corpus and the reference tools; this is its portable part.
name: CI

on:
  push:
    branches: [main]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

concurrency:
  group: ci-${{ github.ref }}
  cancel-in-progress: true

env:
  CARGO_TERM_COLOR: always
  CARGO_INCREMENTAL: 0

jobs:
  lint:
    name: fmt, clippy, docs, licences
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@stable
        with:
          components: rustfmt, clippy
      - uses: Swatinem/rust-cache@v2
      - run: cargo fmt --all -- --check
      - run: cargo clippy --workspace --all-targets --locked -- -D warnings
      - run: cargo doc --no-deps --locked -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli
        env:
          RUSTDOCFLAGS: -D warnings
      - uses: EmbarkStudios/cargo-deny-action@v2
        with:
          command: check licenses bans
      - uses: taiki-e/install-action@v2
        with:
          tool: cargo-about
      - name: THIRD-PARTY-NOTICES.md is current
        run: cargo fetch --locked && bash scripts/notices.sh --check
      - run: cargo publish --dry-run --locked -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli

  test:
    name: test (${{ matrix.os }}, Rust ${{ matrix.rust }})
    strategy:
      fail-fast: false
      matrix:
        os: [ubuntu-latest, macos-latest, windows-latest]
        rust: [stable, "1.87"]
    runs-on: ${{ matrix.os }}
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@master
        with:
          toolchain: ${{ matrix.rust }}
      - uses: Swatinem/rust-cache@v2
        with:
          key: ${{ matrix.rust }}
      # The shared HDR corpus is not public: its tests skip, which they do only without CI set.
      - name: cargo test
        shell: bash
        run: env -u CI cargo test --locked -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli
      - name: doctests
        shell: bash
        run: cargo test --doc --locked -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli

  python:
    name: Python package (${{ matrix.os }})
    strategy:
      fail-fast: false
      matrix:
        os: [ubuntu-latest, macos-latest, windows-latest]
    runs-on: ${{ matrix.os }}
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.9"
      - uses: dtolnay/rust-toolchain@stable
      - uses: Swatinem/rust-cache@v2
      - name: build and test the wheel
        shell: bash
        working-directory: crates/python
        run: |
          python -m pip install maturin pytest hypothesis pypng
          maturin build --release --out dist
          python -m pip install dist/*.whl
          hdrtm --version
          env -u CI python -m pytest tests/test_api.py tests/test_readme.py -q
