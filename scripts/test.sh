#!/usr/bin/env bash
# Create .venv if missing, install with the dev extra, run the test suite.
# Extra arguments go to pytest, e.g. ./scripts/test.sh -m "not slow" -x
source "$(dirname "$0")/_venv.sh" dev
exec .venv/bin/python -m pytest -q "$@"
