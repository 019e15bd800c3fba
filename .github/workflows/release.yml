# The release: the wheels built and tested natively on each platform's hosted runner
# (cibuildwheel, settings in pyproject.toml), the sdist built and a wheel built and tested from
# it; on a v* tag, all of them published to PyPI, then the Blender extension zips built from the
# wheels as PyPI serves them (Blender wants bundled wheels unmodified from PyPI) and attached to
# the GitHub release. docs/platforms.md, "Release workflow", has a row per job;
# tests/python/test_release_workflow.py checks this file against it and against the platforms.
name: release

on:
  push:
    tags: ["v*"]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

jobs:
  wheels:
    name: wheels ${{ matrix.platform }}
    runs-on: ${{ matrix.runner }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - {platform: windows-x64, runner: windows-latest}
          - {platform: macos-arm64, runner: macos-14}
          # macos-13 is retired; macos-15-intel is GitHub's last Intel image.
          - {platform: macos-x64, runner: macos-15-intel}
          - {platform: linux-x64, runner: ubuntu-latest}
    steps:
      - uses: actions/checkout@v7
      - uses: pypa/cibuildwheel@v4.2.0
      - uses: actions/upload-artifact@v7
        with:
          name: dist-wheels-${{ matrix.platform }}
          path: wheelhouse/*.whl

  sdist:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v7
      - uses: actions/setup-python@v7
        with:
          python-version: "3.11"
      - run: python -m pip install build
      - run: python -m build --sdist
      # A wheel from the sdist alone (GLM fetched by cmake/glm.cmake: the runner has none), and
      # the same tests on it as on the cibuildwheel wheels, from the sdist's own copy of them.
      - name: Build and test a wheel from the sdist
        shell: bash
        run: |
          python -m pip wheel --no-deps -w from-sdist dist/*.tar.gz
          python -m pip install from-sdist/*.whl "pytest>=8.2" "pytest-timeout>=2.2" "scipy>=1.11"
          mkdir unpacked && tar xzf dist/*.tar.gz -C unpacked --strip-components=1
          cd unpacked && python -m pytest @tests/native-subset.txt
      - uses: actions/upload-artifact@v7
        with:
          name: dist-sdist
          path: dist/*.tar.gz

  publish:
    if: github.event_name == 'push' && startsWith(github.ref, 'refs/tags/v')
    needs: [wheels, sdist]
    runs-on: ubuntu-latest
    environment:
      name: pypi
      url: https://pypi.org/p/handsculpt
    permissions:
      id-token: write
    steps:
      - uses: actions/download-artifact@v8
        with:
          pattern: dist-*
          path: dist
          merge-multiple: true
      - uses: pypa/gh-action-pypi-publish@release/v1

  zips:
    name: zips ${{ matrix.platform }}
    if: github.event_name == 'push' && startsWith(github.ref, 'refs/tags/v')
    needs: [publish]
    runs-on: ubuntu-latest
    strategy:
      fail-fast: false
      # The wheel tags pip may take for each platform (auditwheel may tag the Linux wheel older
      # than manylinux_2_28 where it qualifies; on macOS pip takes older targets by itself).
      matrix:
        include:
          - {platform: windows-x64, wheel-platforms: win_amd64, pythons: "3.11 3.13"}
          - {platform: macos-arm64, wheel-platforms: macosx_11_0_arm64, pythons: "3.11 3.13"}
          - {platform: macos-x64, wheel-platforms: macosx_10_15_x86_64, pythons: "3.11"}
          - platform: linux-x64
            wheel-platforms: manylinux_2_28_x86_64 manylinux_2_17_x86_64 manylinux2014_x86_64
            pythons: "3.11 3.13"
    steps:
      - uses: actions/checkout@v7
      # scripts/setup makes .venv (3.11) and .venv-3.13 from these: the validators' bpy.
      - uses: actions/setup-python@v7
        with:
          python-version: |
            3.11
            3.13
      # The wheels as PyPI serves them, retried while the new release reaches its index.
      - name: Download the published wheels
        shell: bash
        run: |
          version="${GITHUB_REF_NAME#v}"
          tags=()
          for tag in ${{ matrix.wheel-platforms }}; do tags+=(--platform "$tag"); done
          for python in ${{ matrix.pythons }}; do
            for try in 1 2 3 4 5 6 7 8 9 10; do
              python -m pip download --no-deps --only-binary=:all: -d published \
                "${tags[@]}" --python-version "$python" "handsculpt==$version" && break
              [ "$try" = 10 ] && exit 1
              sleep 30
            done
          done
      - run: >-
          scripts/build-extension ${{ matrix.pythons }} --platform ${{ matrix.platform }}
          --wheels published --dist zips
      - uses: actions/upload-artifact@v7
        with:
          name: zips-${{ matrix.platform }}
          path: zips/*.zip

  release:
    if: github.event_name == 'push' && startsWith(github.ref, 'refs/tags/v')
    needs: [zips]
    runs-on: ubuntu-latest
    permissions:
      contents: write
    steps:
      - uses: actions/download-artifact@v8
        with:
          pattern: zips-*
          path: zips
          merge-multiple: true
      - name: Attach the zips to the GitHub release
        env:
          GH_TOKEN: ${{ github.token }}
          GH_REPO: ${{ github.repository }}
        run: |
          if gh release view "$GITHUB_REF_NAME" >/dev/null 2>&1; then
            gh release upload "$GITHUB_REF_NAME" zips/*.zip --clobber
          else
            gh release create "$GITHUB_REF_NAME" zips/*.zip --verify-tag --generate-notes
          fi
