#!/usr/bin/env bash
# Is a resumed base bitwise the uninterrupted one? The resume test's config, run twice: once whole,
# once killed after its 2nd checkpoint and rerun.
set -u
cd "$(dirname "$0")/.."
source .venv/bin/activate
export HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
R=${OUT:-/tmp/resume_bitwise}; rm -rf $R; mkdir -p $R
python -c "from tests.test_experiment import RESUMABLE; open('$R/whole.yaml','w').write(RESUMABLE.format(root='$R/whole')); open('$R/cut.yaml','w').write(RESUMABLE.format(root='$R/cut'))"
lerobot-resample experiment --config_path=$R/whole.yaml > $R/whole.log 2>&1
setsid lerobot-resample experiment --config_path=$R/cut.yaml > $R/cut1.log 2>&1 &
pid=$!
until [ -f $R/cut/reach-v3/seed0/base/checkpoints/000020/pretrained_model/train_config.json ]; do sleep 0.2; done
kill -9 -- -$pid; wait $pid 2>/dev/null
lerobot-resample experiment --config_path=$R/cut.yaml > $R/cut2.log 2>&1
for s in 000020 000060; do for run in whole cut; do
  echo "$s $run $(sha256sum $R/$run/reach-v3/seed0/base/checkpoints/$s/pretrained_model/model.safetensors | cut -c1-16)"
done; done
grep -o '"resumed": true' $R/cut/stages/reach-v3__seed0__base.json
