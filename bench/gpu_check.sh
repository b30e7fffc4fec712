#!/usr/bin/env bash
# One GPU check of the MuJoCo Warp backend (issue 12), sized for 8 minutes of one H100:
#   install -> env throughput (mjwarp, cuda) -> training-iteration throughput (cuda) -> 50 training
#   iterations -> a short report in $OUT/report.md (default runs/gpu_check/).
# Usage: bash bench/gpu_check.sh [num_envs]        (run from anywhere; default 4096 worlds)
# Offline machines: point PIP_FIND_LINKS at a folder of wheels (CUDA torch, mujoco-warp, warp-lang, ...);
# an existing $VENV (default .venv) with them installed is reused as is.
set -uo pipefail
cd "$(dirname "$0")/.."
N=${1:-4096}
OUT=${OUT:-runs/gpu_check}
VENV=${VENV:-.venv}
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-$PWD/.cache/warp}
mkdir -p "$OUT"
REPORT="$OUT/report.md"
log() { echo "$*" | tee -a "$REPORT"; }
: > "$REPORT"
log "# GPU check of sim.backend=mjwarp ($(date -u +%FT%TZ))"

# 1. install (torch: whatever CUDA build is present or findable; never the CPU pin of requirements-cpu.txt)
start=$SECONDS
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
PY="$VENV/bin/python"
"$PY" -c "import torch" 2>/dev/null || "$PY" -m pip install -q torch
"$PY" -m pip install -q -e ".[gpu]" >"$OUT/install.log" 2>&1 || { log "install failed: see $OUT/install.log"; exit 1; }
log "install: $((SECONDS - start)) s"
"$PY" - <<'PY' | tee -a "$REPORT"
import torch, mujoco, warp, mujoco_warp
name = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "NO CUDA DEVICE"
print(f"device: {name}; torch {torch.__version__} (CUDA {torch.version.cuda}); mujoco {mujoco.__version__}; "
      f"mujoco_warp {mujoco_warp.__version__}; warp {warp.__version__}")
PY
"$PY" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)" || { log "no CUDA device: stopping"; exit 1; }

run() {  # run <label> <timeout s> <command...>: output to $OUT/<label>.log, last lines into the report
    local label=$1 limit=$2; shift 2
    local t0=$SECONDS
    timeout "$limit" "$@" >"$OUT/$label.log" 2>&1
    local rc=$?
    log ""
    log "## $label (rc $rc, $((SECONDS - t0)) s): $*"
    log '```'
    tail -n 8 "$OUT/$label.log" | tee -a "$REPORT"
    log '```'
}

# 2. env throughput: the whole env step and backend.step alone, G1 on the parkour terrain
run env_throughput 120 "$PY" bench/env_throughput.py --backend mjwarp --device cuda --robot g1 \
    --num-envs "$N" --steps 50 --repeats 3
# 3. one full training iteration (collection + PPO + estimators), samples/s
run train_throughput 150 "$PY" bench/train_throughput.py --device cuda --set env.sim.backend=mjwarp \
    --robot g1 --policy vision --num-envs "$N" --iterations 3 --warmup 1 --precisions float32 bf16
# 4. 50 training iterations end to end (the header names backend and device)
run train_50 200 "$PY" train.py --robot g1 --policy vision --device cuda --num-envs "$N" --max-iterations 50 \
    --set env.sim.backend=mjwarp --run-dir "$OUT/train_g1_vision"
log ""
log "targets (issue 12, one H100): >= 100k env-steps/s for G1 on parkour at 4096+ worlds; a full training "
log "iteration >= 50k samples/s. total wall time: $SECONDS s"
