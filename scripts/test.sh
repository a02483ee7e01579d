#!/usr/bin/env bash
# Every test of the repository: the Rust workspace, then the Python package's pytest suite
# against the `nmf` binary the Rust tests built (pybullet provides a third-party URDF and
# its FK). The package is the `nmf/` sources with the extension `cargo test` has just
# built (python/ is a workspace member), so nothing is compiled twice; `pip install
# ./python` builds and installs the same code optimised.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --workspace --locked

venv=.venv-test
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "numpy>=1.23" "pytest>=8" "pybullet==3.2.7"
package=target/python-test
rm -rf "$package"
mkdir -p "$package/nmf"
cp python/nmf/*.py python/nmf/py.typed "$package/nmf/"
cp target/debug/deps/lib_nmf.so "$package/nmf/_nmf.abi3.so"
PYTHONPATH="$PWD/$package" NMF_BIN="$PWD/target/debug/nmf" "$venv/bin/python" -m pytest -q python/tests
