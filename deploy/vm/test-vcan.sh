#!/usr/bin/env bash
# Run the vcan0 test suite (tests/vcan, pytest marker `vcan`) where vcan0 really exists: inside
# the run-in-vm guest, with TCU_REQUIRE_VCAN=1 so a missing vcan0 fails instead of skipping.
# Prints the suite's wall time. Exit status: pytest's, except that "no tests ran" (pytest's 5)
# is a failure here too (status 1); 124/125 come from run-in-vm (timeout / VM not ready).
#
# Usage: deploy/vm/test-vcan.sh [PYTEST_ARGS...]     (default: tests/vcan -q --durations=12)
# Environment: TEST_VCAN_TIMEOUT_S (default 1800) bounds the whole VM run.
set -uo pipefail

script_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)
project_dir=$(cd "$script_dir/../.." && pwd -P)
cd "$project_dir" || exit 125
python=$project_dir/.venv/bin/python
[ -x "$python" ] || {
    echo "test-vcan: $python missing: create the project's virtual environment first (make test)" >&2
    exit 125
}
[ "$#" -gt 0 ] || set -- tests/vcan -q --durations=12  # the slowest tests: where the time goes

start_s=$(date +%s.%N)
TCU_REQUIRE_VCAN=1 "$script_dir/run-in-vm" --timeout "${TEST_VCAN_TIMEOUT_S:-1800}" -- \
    "$python" -m pytest -m vcan -p no:cacheprovider "$@"
rc=$?
end_s=$(date +%s.%N)
wall_s=$(awk -v a="$start_s" -v b="$end_s" 'BEGIN { printf "%.1f", b - a }')

if [ "$rc" -eq 5 ]; then
    echo "test-vcan: FAILED: no vcan tests ran (pytest exit 5) in ${wall_s} s" >&2
    exit 1
fi
echo "test-vcan: vcan suite in the VM: exit $rc, wall time ${wall_s} s (boot, imports and tests)"
exit "$rc"
