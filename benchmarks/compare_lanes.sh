#!/usr/bin/env bash
# Issue 7's comparison as run on the project's 2-core machine: one `cmfbo compare` process
# ("lane") per sampler, all on one SQLite storage, in the background, each resumable.
#
#   benchmarks/compare_lanes.sh RUN_DIR [OBJECTIVE] [SAMPLERS] [SEEDS] [extra compare args...]
#   benchmarks/compare_lanes.sh /work/runs                           # morphology, 5 samplers, 3 seeds
#   benchmarks/compare_lanes.sh /work/runs deepmimic cmfbo,gp 2 --skill walk
#
# Each lane runs `python -m cmfbo_cli compare OBJECTIVE --preset bench --samplers S --seeds N
# --final-check-seeds 0 --rollout-workers 1` from this checkout, nice 5, logging to
# RUN_DIR/lane_<objective>_<sampler>[_<extra args>].log; the storage is RUN_DIR/compare_<objective>.db and the
# checkpoints RUN_DIR/ckpt_<objective>. Rerunning the same line resumes every lane (finished
# studies are read back, not rerun). Once every lane has finished, one more call without
# --final-check-seeds 0 runs the final check and writes the outputs:
#
#   python -m cmfbo_cli compare morphology --preset bench --samplers cmfbo,gp,tpe,boca,gp-ucb \
#       --seeds 3 --storage sqlite:///RUN_DIR/compare_morphology.db \
#       --checkpoint-dir RUN_DIR/ckpt_morphology --out docs/compare/morphology
#
# With PER_SEED=1 in the environment each (sampler, seed) is its own lane (`--seeds 1
# --first-seed K`, log lane_<objective>_<sampler>_s<K>[...].log), so a sampler's seeds run side by
# side instead of one after the other; FIRST_SEED=K (with PER_SEED=1) starts at seed K, so SEEDS
# is then one past the last seed (more seeds for a finished comparison):
#
#   PER_SEED=1 benchmarks/compare_lanes.sh /work/runs morphology cmfbo 3 --pruner fidelity
#   PER_SEED=1 FIRST_SEED=12 benchmarks/compare_lanes.sh /work/runs morphology gp 15   # seeds 12-14
#
# With more lanes than cores the lanes share the cores; the comparison's figures are in samples,
# not seconds, so sharing changes only the wall time. One rollout worker per trial (in the
# trial's process) because the lanes already keep every core busy.
set -euo pipefail
run_dir=${1:?usage: $0 RUN_DIR [OBJECTIVE] [SAMPLERS] [SEEDS] [extra args...]}
mkdir -p "$run_dir"
run_dir=$(cd "$run_dir" && pwd)
objective=${2:-morphology}
samplers=${3:-cmfbo,gp,tpe,boca,gp-ucb}
seeds=${4:-3}
shift $(( $# < 4 ? $# : 4 ))
root=$(cd "$(dirname "$0")/.." && pwd)
git -C "$root" log --oneline -1 > "$run_dir/commit_$objective"
# Extra arguments (e.g. --pruner fidelity) name the lanes' logs and outputs apart.
tag=""
if [ $# -gt 0 ]; then tag="_$(printf '%s' "$*" | tr -cs 'A-Za-z0-9' '-')"; fi
IFS=, read -r -a names <<< "$samplers"
# A lane is "sampler" (its seeds in turn) or, with PER_SEED=1, "sampler:seed".
lanes=()
for s in "${names[@]}"; do
    if [ "${PER_SEED:-0}" = 1 ]; then
        for ((k = ${FIRST_SEED:-0}; k < seeds; k++)); do lanes+=("$s:$k"); done
    else
        lanes+=("$s")
    fi
done
for lane in "${lanes[@]}"; do
    s=${lane%%:*}
    if [ "$lane" = "$s" ]; then
        seed_args=(--seeds "$seeds"); name=$s
    else
        seed_args=(--seeds 1 --first-seed "${lane#*:}"); name="${s}_s${lane#*:}"
    fi
    log="$run_dir/lane_${objective}_$name$tag.log"
    (
        cd "$root"
        echo "start $(date -u +%FT%TZ) $(git log --oneline -1) load $(cut -d' ' -f1-3 /proc/loadavg)"
        rc=0
        nice -n 5 python -m cmfbo_cli compare "$objective" --preset bench --samplers "$s" \
            "${seed_args[@]}" --final-check-seeds 0 --rollout-workers 1 \
            --storage "sqlite:///$run_dir/compare_$objective.db" \
            --checkpoint-dir "$run_dir/ckpt_$objective" --out "$run_dir/out_${objective}_$name$tag" \
            --no-progress "$@" || rc=$?
        echo "end $(date -u +%FT%TZ) rc=$rc load $(cut -d' ' -f1-3 /proc/loadavg)"
    ) > "$log" 2>&1 < /dev/null &
    echo "lane $name: pid $!, log $log"
done
