#!/usr/bin/env bash
# The runtime on ARM64 (a Jetson Orin's, a Raspberry Pi 5's, an RK3588's CPU) under qemu-user
# emulation, end to end, against x86-64 (docs/arm64.md): an arm64 Debian root, the runtime
# installed as an ARM user installs it (`pip install -e .`; rclpy comes from the ROS
# distribution on a robot), then `fmvnet kitti2bag`, `fmvnet replay` and `fmvnet eval` on real
# KITTI scans there and here; the labelled bags' label fields must agree on >= 99.9 % of points.
#
#   sudo .ci/arm64_check.sh          # on a Debian/Ubuntu x86-64 host, as root (mount, chroot)
#
# Environment: SEQUENCE (default ../shared/data/semantickitti/sequences/00 beside the checkout),
# SCANS (inclusive range, default 0-2: emulation is slow), ROOT (the arm64 root, kept between
# runs, default /var/tmp/fmvnet-arm64), HOST_PYTHON (an x86-64 Python with this tree installed,
# default python3). Timings under emulation mean nothing; the script reports none.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
SEQUENCE=$(realpath "${SEQUENCE:-$REPO/../shared/data/semantickitti/sequences/00}")
SCANS=${SCANS:-0-2}
ROOT=${ROOT:-/var/tmp/fmvnet-arm64}
HOST_PYTHON=${HOST_PYTHON:-python3}
MODEL=models/cpu_fmvnet_p24_semantickitti_64x512.onnx
OUT=$(mktemp -d /tmp/fmvnet-arm64-check.XXXXXX)

command -v qemu-aarch64-static >/dev/null && command -v debootstrap >/dev/null || {
  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q qemu-user-static binfmt-support debootstrap; }
[ -e /proc/sys/fs/binfmt_misc/register ] || mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc
update-binfmts --enable qemu-aarch64

if [ ! -x "$ROOT/usr/bin/python3" ]; then  # Debian bookworm: Python 3.11
  debootstrap --arch=arm64 --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates bookworm "$ROOT"
fi
cp /etc/ssl/certs/ca-certificates.crt "$ROOT/etc/ssl/certs/"
cp /etc/resolv.conf "$ROOT/etc/"

# This tree (tracked and untracked files git does not ignore) at /src/fmvnet; the scans and the
# results are mounted, not copied (the KITTI licence is non-commercial).
rm -rf "$ROOT/src/fmvnet" && mkdir -p "$ROOT/src/fmvnet" "$ROOT/data/sequence" "$ROOT/out"
git ls-files -coz --exclude-standard | tar --null -T - -cf - | tar -xf - -C "$ROOT/src/fmvnet"
unmount() { for dir in out data/sequence proc; do mountpoint -q "$ROOT/$dir" && umount "$ROOT/$dir"; done; true; }
trap unmount EXIT
mount --bind "$SEQUENCE" "$ROOT/data/sequence" && mount -o remount,bind,ro "$ROOT/data/sequence"
mount --bind "$OUT" "$ROOT/out"
mount -t proc proc "$ROOT/proc"
# No /sys: with the host's CPU topology there, ONNX Runtime's cpuinfo goes on to parse qemu-user's
# /proc/cpuinfo (the host's, x86) as an ARM CPU's and crashes `import onnxruntime` (SIGSEGV, qemu
# 7.2, onnxruntime 1.32.0). Without it, cpuinfo says it failed and the CPU EP runs all the same.

# One recipe for both machines: kitti2bag, replay (offline, the node's pipeline), eval of the
# model on the scans and of the labelled bag.
run_pipeline() {  # PYTHON SEQUENCE OUT
  local fmvnet="$1 -m fmvnet_ros.cli"
  $fmvnet kitti2bag "$2" "$3/kitti" --scans "$SCANS"
  $fmvnet replay "$3/kitti" --out "$3/labelled" --model "$MODEL" -p precision:=fp32 --json > "$3/replay.json"
  $fmvnet eval "$MODEL" "$2" --scans "$SCANS" --precision fp32 --json > "$3/eval_model.json"
  $fmvnet eval "$3/labelled" --json > "$3/eval_bag.json"
}
declare -f run_pipeline > "$ROOT/out/run_pipeline.sh"

chroot "$ROOT" /usr/bin/env -i HOME=/root PATH=/usr/local/bin:/usr/bin:/bin LANG=C.UTF-8 SCANS="$SCANS" MODEL="$MODEL" \
  /bin/bash -euo pipefail -c '
    echo "machine: $(uname -m), $(python3 --version)"
    [ -x /opt/fmvnet/bin/python ] || python3 -m venv /opt/fmvnet
    cd /src/fmvnet && /opt/fmvnet/bin/pip install -q -e .
    /opt/fmvnet/bin/python -c "from fmvnet_core.support.timing import cpu_description; print(cpu_description())"
    source /out/run_pipeline.sh && mkdir /out/arm64 && run_pipeline /opt/fmvnet/bin/python /data/sequence /out/arm64'

echo "machine: $(uname -m)"
mkdir "$OUT/x86_64" && run_pipeline "$HOST_PYTHON" "$SEQUENCE" "$OUT/x86_64"

echo "results: $OUT"
"$HOST_PYTHON" - "$OUT" <<'EOF'
"""The two machines' bags and scores side by side; exit status 1 below 99.9 % label agreement."""
import json
import sys
from pathlib import Path

import numpy as np

from fmvnet_core.data.bags import read_clouds, read_transforms
from fmvnet_core.runtime.topics import OUTPUT_TOPIC

out = Path(sys.argv[1])
arm, x86 = out / "arm64", out / "x86_64"


def differences(a: np.ndarray, x: np.ndarray) -> str:
    differ = a != x
    if not differ.any():
        return "identical"
    return f"{np.count_nonzero(differ)} of {differ.size} differ, by <= {np.abs(a.astype(np.float64) - x).max():.3g}"


# kitti2bag: every field of the clouds, and the poses.
clouds = list(zip(read_clouds(arm / "kitti"), read_clouds(x86 / "kitti"), strict=True))
for name in clouds[0][0].cloud.dtype.names:
    both = [np.concatenate([pair[i].cloud[name] for pair in clouds]) for i in (0, 1)]
    print(f"kitti2bag {name}: {differences(*both)}")
poses = [np.stack([matrix for *_, matrix in read_transforms(machine / "kitti")]) for machine in (arm, x86)]
print(f"kitti2bag /tf poses: {differences(*poses)}")
for name in ("eval_model.json", "eval_bag.json"):  # the scores, not the paths and providers
    scores = [{k: v for k, v in json.loads((machine / name).read_text()).items() if k in ("points", "iou", "accuracy")}
              for machine in (arm, x86)]
    print(f"{name}: points, IoUs and accuracy {'identical' if scores[0] == scores[1] else 'DIFFERENT'} on the two machines")
agree = points = 0
for a, x in zip(read_clouds(arm / "labelled", OUTPUT_TOPIC), read_clouds(x86 / "labelled", OUTPUT_TOPIC), strict=True):
    if len(a.cloud) != len(x.cloud):
        sys.exit(f"scan at {a.stamp_ns} ns: {len(a.cloud)} labelled points on arm64, {len(x.cloud)} on x86-64")
    agree += int(np.count_nonzero(a.cloud["label"] == x.cloud["label"]))
    points += len(a.cloud)
    print(f"replay confidence, scan at {a.stamp_ns} ns: {differences(a.cloud['confidence'], x.cloud['confidence'])}")
share = agree / points
print(f"replay: labels agree on {agree} of {points} points ({100 * share:.4f} %), {OUTPUT_TOPIC}")
sys.exit(0 if share >= 0.999 else 1)
EOF
