#!/usr/bin/env bash
# Regenerates every docs/results/accuracy_*, ablations_*, noise_* and bones_* file.
#
#   pip install ".[train,viz]" && stpotr fetch && bash training/accuracy.sh
#
# Trains what is missing under runs/ (weights made with LAFAN1 stay there: CC BY-NC-ND, never
# committed), then evaluates. On a 2-core CPU the trainings take about 3 hours in all; with weights
# already in runs/ only the evaluations run (a few minutes). Add STPOTR_H36M=/path/data_3d_h36m.npz
# to also run the Human3.6M protocol.
set -euo pipefail
cd "$(dirname "$0")/.."
T=runs/lafan1
IN="--data lafan1_in_domain --speeds 0.8,1.0,1.25 --bone-scale 0.1 --threads 1"
RECIPE="$IN --turn 0.5 --weight lafan1/=4"

train() {  # train OUT ARGS...: skipped when OUT exists
  local out=$1; shift
  [ -f "$out" ] || python -m training.train "$@" --out "$out"
}

# LAFAN1 in-domain: two recipes for STPOTR small (chosen between on LAFAN1 validation data), the
# plain MLP with the same recipe and without its extras, the Hip-Only GRU.
train $T/small_v2.safetensors $RECIPE
train $T/small_v3.safetensors $RECIPE --val-on lafan1/ --loss norm
train $T/mlp_v2.safetensors $RECIPE --model mlp
train $T/mlp_v3.safetensors $RECIPE --val-on lafan1/ --loss norm --model mlp
train $T/mlp.safetensors $IN --model mlp
train $T/hip_gru.safetensors $IN --model hip_gru
# Table-2 ablations, noise: one shorter recipe, the same split.
for a in full no_shared_attention shared_attention_traj_to_pose no_end_attention post_norm; do
  train $T/abl_$a.safetensors $IN --steps 2000 --ablation $a
done
train $T/abl_full_noise2cm.safetensors $IN --steps 2000 --noise 0.02

E="python -m training.evaluate"
$E --protocol lafan1_in_domain_val --model "stpotr v2=$T/small_v2.safetensors" \
  --model "stpotr v3=$T/small_v3.safetensors" --model "mlp v1=$T/mlp.safetensors" \
  --model "mlp v2=$T/mlp_v2.safetensors" --model "mlp v3=$T/mlp_v3.safetensors" \
  --note "Choosing recipes on validation data: v3 (norm loss, checkpoint chosen on LAFAN1 validation) for both."
$E --protocol lafan1_in_domain --skeletons stpotr \
  --model "stpotr=$T/small_v3.safetensors" --model "mlp=$T/mlp_v3.safetensors" \
  --model "stpotr v2=$T/small_v2.safetensors" --model "mlp v1=$T/mlp.safetensors" \
  --model "hip_gru=$T/hip_gru.safetensors" --bone-study
$E --protocol lafan1_in_domain --name ablations_lafan1_in_domain --skeletons full \
  --model full=$T/abl_full.safetensors \
  --model no_shared_attention=$T/abl_no_shared_attention.safetensors \
  --model shared_attention_traj_to_pose=$T/abl_shared_attention_traj_to_pose.safetensors \
  --model no_end_attention=$T/abl_no_end_attention.safetensors \
  --model post_norm=$T/abl_post_norm.safetensors
$E --protocol lafan1_in_domain --name noise_lafan1_in_domain --noise-study --skeletons "noise 2 cm" \
  --model "no noise=$T/abl_full.safetensors" --model "noise 2 cm=$T/abl_full_noise2cm.safetensors"
# Cross-dataset: the bundled default (permissive data only) on both LAFAN1 takes, next to the
# previous bundled default (the same data without bone-length and turn augmentation).
P=runs/bundled/previous.safetensors
B="--speeds 0.6,0.8,1.0,1.25 --bone-scale 0.15 --turn 0.5 --threads 1"
mkdir -p runs/bundled
[ -f $P ] || git show 4e6ac4e:python/stpotr/weights/small.safetensors > $P
train runs/bundled/mlp.safetensors $B --model mlp
train runs/bundled/small.safetensors $B
$E --protocol cross_dataset --skeletons stpotr --model stpotr=bundled \
  --model "stpotr (previous, no bone/turn aug)=$P" --model "mlp=runs/bundled/mlp.safetensors" \
  --noise-study --bone-study
$E --protocol permissive --skeletons stpotr --model stpotr=bundled --model "stpotr (previous)=$P"
if [ -n "${STPOTR_H36M:-}" ]; then
  train runs/h36m/small.safetensors --data h36m --speeds 0.8,1.0,1.25 --bone-scale 0.1
  $E --protocol h36m --model stpotr=runs/h36m/small.safetensors --out runs/h36m
fi
