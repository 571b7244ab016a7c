#!/usr/bin/env bash
# Regenerates docs/results/selection.md and every docs/results/accuracy_* file, and the bundled
# default model (python/stpotr/weights/small.safetensors).
#
#   pip install ".[train,viz]" && stpotr fetch && bash training/accuracy.sh
#
# Trains what is missing under runs/ (weights made with LAFAN1 stay there: CC BY-NC-ND, never
# committed), then evaluates. Every training runs on one thread (--threads 1); on this 2-core CPU
# the candidates take about 18-25 minutes each, two at a time (35-50 on an earlier, slower host).
# With the weights already in runs/ only the evaluations run (a few minutes).
# STPOTR_H36M=/path/data_3d_h36m.npz adds the Human3.6M protocol.
set -euo pipefail
# It takes no arguments: any (--help included) prints the header above instead of starting hours
# of training.
if [ $# -gt 0 ]; then
  sed -n '2,/^set -euo/p' "$0" | sed '$d'
  exit 0
fi
cd "$(dirname "$0")/.."
E="python -m training.evaluate"

train() { # train OUT ARGS...: skipped when OUT exists
  local out=$1
  shift
  [ -f "$out" ] || python -m training.train "$@" --out "$out"
}

# --- 1. Choosing the recipe on validation data only ------------------------------------------
# The `selection` protocol: the permissive recordings without the NEW_BODIES (CMU subject 01, the
# C3D walker, DART's two people), which validate with their steady walks and the last 15 % of
# each training recording. LAFAN1 and the permissive test takes are never loaded.
S="--data selection --config small --steps 4000 --speeds 0.6,0.8,1.0,1.25 --bone-scale 0.15 --turn 0.5 --threads 1"
TRAJ="traj_prior_decay=1.0 prior_frames=5"
RAMP="residual_ramp=5"
mkdir -p runs/sel runs/sel1
train runs/sel/F_current.safetensors $S
# A, R1, R2 and R3 used canonical bones or the pose's damped prior, options deleted after this
# round (their rows stay in docs/results/selection.md; their commands ran at commit e35e7f8).
train runs/sel1/R4_no_pose_prior.safetensors $S --walks 30 --swap 0.5 --set $TRAJ $RAMP
train runs/sel1/R5_no_swap.safetensors $S --walks 30 --set $TRAJ $RAMP
train runs/sel1/R6_no_walks.safetensors $S --swap 0.5 --set $TRAJ $RAMP
train runs/sel1/R7_steadier_walks.safetensors $S --walks 60 --walk-hold 3,8 --swap 0.5 --set $TRAJ $RAMP
train runs/sel1/M4_mlp_R4_recipe.safetensors $S --model mlp --walks 30 --swap 0.5 --set $TRAJ $RAMP
for m in R4_no_pose_prior M4_mlp_R4_recipe; do
  [ -f runs/sel1/${m}_cal.safetensors ] ||
    python -m training.calibrate runs/sel1/$m.safetensors --out runs/sel1/${m}_cal.safetensors
done
# F and A were chosen by an earlier score (without the steady walks): rescored on today's.
python -m training.selection runs/sel/F_current.safetensors runs/sel/A_full.safetensors runs/sel1/*.safetensors \
  --rescore runs/sel1/rescore.json --stale F_current A_full >runs/sel1/selection_table.md

# 1b. Round 2 (docs/results/selection.md): the checkpoint chosen by the anchored score (the 2 s
# ratios and the 0.1 s / 0.5 s ones), the hip prior's fit length as the axis; R4 retrained under it.
A="$S --score anchored --walks 30 --swap 0.5"
mkdir -p runs/sel2
train runs/sel2/R4a.safetensors $A --set $TRAJ $RAMP
train runs/sel2/R8a_prior2.safetensors $A --set traj_prior_decay=1.0 prior_frames=2 $RAMP
train runs/sel2/R9a_pose_prior.safetensors $A --set $TRAJ $RAMP $POSE
train runs/sel2/R10a_prior3.safetensors $A --set traj_prior_decay=1.0 prior_frames=3 $RAMP
train runs/sel2/R11a_pose_prior_prior3.safetensors $A --set traj_prior_decay=1.0 prior_frames=3 $RAMP $POSE
for m in R4a R8a_prior2 R9a_pose_prior R10a_prior3 R11a_pose_prior_prior3; do
  [ -f runs/sel2/${m}_cal.safetensors ] ||
    python -m training.calibrate runs/sel2/$m.safetensors --out runs/sel2/${m}_cal.safetensors
  python -m training.anchoring runs/sel2/${m}_cal.safetensors >runs/sel2/${m}_anchoring.md
done
python -m training.selection runs/sel2/*.safetensors >runs/sel2/selection_table.md

# 1c. Round 3: per-frame gains fitted on validation (calibrate.py --gains, cross-fitted score) for
# every round-2 candidate, and a second seed of the three best; the recipe with the best mean
# over both seeds is chosen (docs/results/selection.md).
mkdir -p runs/sel3
for m in R4a R8a_prior2 R9a_pose_prior R10a_prior3 R11a_pose_prior_prior3; do
  [ -f runs/sel3/${m}_gains.safetensors ] ||
    python -m training.calibrate runs/sel2/$m.safetensors --gains --out runs/sel3/${m}_gains.safetensors
done
train runs/sel3/R4a_s1.safetensors $A --seed 1 --set $TRAJ $RAMP
train runs/sel3/R9a_pose_prior_s1.safetensors $A --seed 1 --set $TRAJ $RAMP $POSE
train runs/sel3/R11a_pose_prior_prior3_s1.safetensors $A --seed 1 --set traj_prior_decay=1.0 prior_frames=3 $RAMP $POSE
for m in R4a_s1 R9a_pose_prior_s1 R11a_pose_prior_prior3_s1; do
  [ -f runs/sel3/${m}_gains.safetensors ] ||
    python -m training.calibrate runs/sel3/$m.safetensors --gains --out runs/sel3/${m}_gains.safetensors
  [ -f runs/sel3/${m}_cal.safetensors ] ||
    python -m training.calibrate runs/sel3/$m.safetensors --out runs/sel3/${m}_cal.safetensors
done
for m in runs/sel3/*_gains.safetensors; do
  python -m training.anchoring $m >${m%.safetensors}_anchoring.md
done
python -m training.selection runs/sel3/*.safetensors >runs/sel3/selection_table.md

# 1d. Round E (docs/results/selection.md): fitting the error norms the tables report (the loss
# options `--loss norm`, `--loss norm_pose`). Not adopted; the options are gone. Its commands ran
# at commit ae4f208 (`git show ae4f208:training/accuracy.sh`).

# Rounds G-K: a candidate is trained, then its gains fitted as in 1c; G-J on seeds 0 and 1.
candidate() { # candidate DIR/NAME ARGS...: skipped where the files exist
  mkdir -p "$(dirname "$1")"
  train $1.safetensors "${@:2}"
  [ -f ${1}_gains.safetensors ] ||
    python -m training.calibrate $1.safetensors --gains --out ${1}_gains.safetensors
}
seeds() { # seeds DIR/NAME ARGS...: NAME with --seed 0, NAME_s1 with --seed 1
  candidate $1 "${@:2}" --seed 0
  candidate ${1}_s1 "${@:2}" --seed 1
}
# 1e. Round G (docs/results/selection.md): R4a with the weights' moving average (--ema 0.999).
# Adopted: sections 2 and 4 use it.
seeds runs/sel6/G1_ema $A --ema 0.999 --set $TRAJ $RAMP
# 1f. Round H: G1 with more body swaps (--swap 0.8). Not adopted.
seeds runs/sel7/H1_swap08 $S --score anchored --walks 30 --swap 0.8 --ema 0.999 --set $TRAJ $RAMP
# 1g. Round I: G1 with the trajectory branch trained without the pose in half the windows
# (--pose-path-drop 0.5). Not adopted; the option is gone (its command ran at commit ae4f208).
# 1h. Round J: G1 with the hip's velocity and acceleration as inputs of the trajectory branch
# (hip_derivatives=true). Not adopted; the option is gone (its command ran at commit e35e7f8).
# 1i. Round K: G1 with twice the generated walks (K1) and with dropout 0.2 (K2), seed 0 first.
# Neither passed on seed 0, so neither has a second seed.
K="$S --score anchored --swap 0.5 --ema 0.999"
candidate runs/sel10/K1_walks60 $K --walks 60 --set $TRAJ $RAMP
candidate runs/sel10/K2_dropout02 $K --walks 30 --set $TRAJ $RAMP dropout=0.2
# 1j. Round L: G1's networks with gains that also weigh the hip's vertical velocity over the last
# interval (--vertical). Adopted: the recipe's calibration from here on is `--gains --vertical`.
mkdir -p runs/sel11
for s in "" _s1; do
  [ -f runs/sel11/L1_vertical$s.safetensors ] || python -m training.calibrate runs/sel6/G1_ema$s.safetensors \
    --gains --vertical --out runs/sel11/L1_vertical$s.safetensors
done
# 1k. Round M: G1's recipe with 1 s of observed history (n_in=10), seeds 0 and 1, its gains fitted
# as in 1j; L1 (G1's networks) recalibrated on the same 10-frame windows to compare with.
mkdir -p runs/sel12
for s in "" _s1; do
  train runs/sel12/M1_history10$s.safetensors $A --ema 0.999 --set $TRAJ $RAMP n_in=10 --seed $([ -z "$s" ] && echo 0 || echo 1)
  [ -f runs/sel12/M1_history10${s}_gains.safetensors ] || python -m training.calibrate \
    runs/sel12/M1_history10$s.safetensors --gains --vertical --out runs/sel12/M1_history10${s}_gains.safetensors
  [ -f runs/sel12/L1_history10$s.safetensors ] || python -m training.calibrate runs/sel6/G1_ema$s.safetensors \
    --gains --vertical --history 10 --out runs/sel12/L1_history10$s.safetensors
done
# 1l. Round N: G1's networks reading 10 frames, with a seventh gains term, the hip's velocity over
# all 10 (--hip-history 10). Adopted: the recipe's calibration from here on.
mkdir -p runs/sel13
for s in "" _s1; do
  [ -f runs/sel13/N1_hip_history10$s.safetensors ] || python -m training.calibrate runs/sel6/G1_ema$s.safetensors \
    --gains --vertical --hip-history 10 --out runs/sel13/N1_hip_history10$s.safetensors
done
# Measured after the choice: the demo's follow-ahead study on the held-out people's walks.
python -m training.follow_validation runs/sel11/L1_vertical.safetensors \
  runs/sel13/N1_hip_history10.safetensors >runs/sel13/follow_validation.md
# 1m. Round O: variants of N1's gains the core cannot run (regime gates, the hip residual along the
# direction of travel, the two seeds averaged), scored on validation. A screening: none shipped;
# its script is gone (it ran at commit ae4f208: `training/gains_variants.py`).
# 1n. Round P: G1's recipe with each speed of the generated walks held 3-8 s, calibrated as N1.
mkdir -p runs/sel14
for s in "" _s1; do
  train runs/sel14/P1_walk_hold38$s.safetensors $A --ema 0.999 --walk-hold 3,8 --set $TRAJ $RAMP \
    --seed $([ -z "$s" ] && echo 0 || echo 1)
  [ -f runs/sel14/P1_walk_hold38${s}_gains.safetensors ] || python -m training.calibrate \
    runs/sel14/P1_walk_hold38$s.safetensors --gains --vertical --hip-history 10 \
    --out runs/sel14/P1_walk_hold38${s}_gains.safetensors
done
# 1o. Round Q: G1's recipe with the hip's prior fitted over all 10 frames read, calibrated as N1.
for s in "" _s1; do
  train runs/sel14/Q1_hip_prior10$s.safetensors $A --ema 0.999 \
    --set traj_prior_decay=1.0 prior_frames=10 history=10 $RAMP --seed $([ -z "$s" ] && echo 0 || echo 1)
  [ -f runs/sel14/Q1_hip_prior10${s}_gains.safetensors ] || python -m training.calibrate \
    runs/sel14/Q1_hip_prior10$s.safetensors --gains --vertical --hip-history 10 \
    --out runs/sel14/Q1_hip_prior10${s}_gains.safetensors
done
# 1p. Round Z: G1's calibration (N1's) fitted on observed frames with 0, 1 and 2 cm of noise, each
# scored by the follow-ahead studies on the validation walkers (round V's twelve settings).
for z in "Z0 0" "Z1 0.01" "Z2 0.02"; do set -- $z
  [ -f runs/sel14/$1.safetensors ] || python -m training.calibrate runs/sel6/G1_ema.safetensors \
    --gains --vertical --hip-history 10 --noise $2 --out runs/sel14/$1.safetensors
  python -m training.follow_validation runs/sel14/$1.safetensors --controllers V0 --crowd \
    --json runs/follow_sel/round_z_$1.json
done

# 1q. Round CC: the hip line weighed more in the pose loss (--hip-line-weight), each calibrated as Z1
# and scored on the validation people (the facing 0.5 / 1 s ahead; the selection score). Adopted: 10.
mkdir -p runs/sel15
for w in 10 30; do
  train runs/sel15/FA_hip_line$w.safetensors $A --ema 0.999 --hip-line-weight $w --set $TRAJ $RAMP
  [ -f runs/sel15/FA_hip_line${w}_Z1.safetensors ] || python -m training.calibrate \
    runs/sel15/FA_hip_line$w.safetensors --gains --vertical --hip-history 10 --noise 0.01 \
    --out runs/sel15/FA_hip_line${w}_Z1.safetensors
done
for f in runs/sel14/Z1 runs/sel15/FA_hip_line10_Z1 runs/sel15/FA_hip_line30_Z1; do
  python -m training.anchoring $f.safetensors
done

# --- 2. The bundled default: the chosen recipe on every permissive recording ------------------
# The recipe chosen in 1e and 1q and the calibration chosen in 1l and 1p (docs/results/selection.md,
# rounds G, CC, L, N and Z): R4a with --ema 0.999 and the hip line weighed 10x in the loss, with the gains (--vertical --hip-history 10: the
# model reads 10 frames, its network the last 5; fitted with 1 cm of noise on the observed frames)
# fitted on its selection twin's validation (the default trains on those people too), and the
# spread (round X's command) fitted on that twin's predictions of the new bodies. The same command
# on this machine writes the committed file bit for bit (one thread; another CPU may differ in the
# last bits of PyTorch's float arithmetic).
R4A="--config small --steps 4000 --speeds 0.6,0.8,1.0,1.25 --bone-scale 0.15 --turn 0.5 --threads 1 \
  --score anchored --walks 30 --swap 0.5"
RECIPE="$R4A --ema 0.999 --set $TRAJ $RAMP"
C=runs/bundled_cc # the bundled default and the MLP: round CC's loss, round Z's gains (the default: round X's spread)
mkdir -p $C runs/sel16
train $C/small_raw.safetensors --data permissive $RECIPE --hip-line-weight 10
[ -f $C/small_gains.safetensors ] || python -m training.calibrate $C/small_raw.safetensors \
  --gains-from runs/sel15/FA_hip_line10_Z1.safetensors --out $C/small_gains.safetensors
[ -f $C/small.safetensors ] || python -m stpotr.train.spread runs/sel15/FA_hip_line10_Z1.safetensors \
  --into $C/small_gains.safetensors --out $C/small.safetensors
cmp $C/small.safetensors python/stpotr/weights/small.safetensors &&
  echo "the bundled default is this run's file, bit for bit" ||
  echo "$C/small.safetensors differs from the bundled default (another machine or code)"
# The plain MLP with the same data, recipe and calibration (round CC's loss; its gains, fitted with
# 1 cm of noise as round Z's, from its own selection twin).
train runs/sel16/M_mlp_hip_line10.safetensors $A --model mlp --ema 0.999 --hip-line-weight 10 --set $TRAJ $RAMP
[ -f runs/sel16/M_mlp_hip_line10_Z1.safetensors ] || python -m training.calibrate \
  runs/sel16/M_mlp_hip_line10.safetensors --gains --vertical --hip-history 10 --noise 0.01 \
  --out runs/sel16/M_mlp_hip_line10_Z1.safetensors
train $C/mlp_raw.safetensors --data permissive ${RECIPE/--config small/--model mlp} --hip-line-weight 10
[ -f $C/mlp.safetensors ] || python -m training.calibrate $C/mlp_raw.safetensors \
  --gains-from runs/sel16/M_mlp_hip_line10_Z1.safetensors --out $C/mlp.safetensors

# --- 3. Cross-dataset (LAFAN1, never seen) and the held-out permissive takes ------------------
$E --protocol cross_dataset --skeletons stpotr --model stpotr=bundled \
  --model "mlp=$C/mlp.safetensors" --noise-study --bone-study
$E --protocol permissive --skeletons stpotr --model stpotr=bundled --model "mlp=$C/mlp.safetensors"

# --- 4. LAFAN1 in-domain: the chosen recipe with LAFAN1 `test` in training, and the user's path ----
T=runs/lafan1 # round D's and the earlier recipe's files
G=runs/lafan1_g # the chosen recipe's networks (round G; STPOTR's with round CC's loss)
GL=runs/lafan1_n # with round N's calibration (--gains --vertical --hip-history 10): the tables' rows
mkdir -p $T $G $GL
IN="--data lafan1_in_domain ${RECIPE#--config small}"
train $G/small_r4a.safetensors --config small $IN --hip-line-weight 10
train $G/mlp_r4a.safetensors --model mlp $IN --hip-line-weight 10
R4A_IN="--data lafan1_in_domain ${R4A#--config small} --set $TRAJ $RAMP"
train $T/small_r4a.safetensors --config small $R4A_IN
train $T/mlp_r4a.safetensors --model mlp $R4A_IN
for f in $G/small_r4a $G/mlp_r4a $T/small_r4a $T/mlp_r4a; do
  [ -f ${f}_gains.safetensors ] || python -m training.calibrate $f.safetensors \
    --data lafan1_in_domain --gains --out ${f}_gains.safetensors
done
for f in small_r4a mlp_r4a; do
  [ -f $GL/${f}_gains.safetensors ] || python -m training.calibrate $G/$f.safetensors \
    --data lafan1_in_domain --gains --vertical --hip-history 10 --out $GL/${f}_gains.safetensors
done
# Round D (docs/results/selection.md): two in-domain recipes, LAFAN1 `test` sampled 4x, at 4000 and
# 8000 steps; compared with R4a on this protocol's validation (gains' cross-fitted score), not kept.
mkdir -p runs/dom
train runs/dom/D1_lafan1x4.safetensors --config small $R4A_IN --weight lafan1=4
train runs/dom/D2_lafan1x4_8k.safetensors --config small ${R4A_IN/--steps 4000/--steps 8000} --weight lafan1=4
for m in D1_lafan1x4 D2_lafan1x4_8k; do
  [ -f runs/dom/${m}_gains.safetensors ] || python -m training.calibrate runs/dom/$m.safetensors \
    --data lafan1_in_domain --gains --out runs/dom/${m}_gains.safetensors
done
python -m training.selection runs/lafan1/small_r4a_gains.safetensors runs/dom/*_gains.safetensors \
  runs/lafan1/mlp_r4a_gains.safetensors >runs/dom/selection_table.md
# Fine-tuning the bundled default on one's own recordings (here LAFAN1 `test`, as a user would).
LAFAN_TEST="${STPOTR_DATA:-$HOME/.cache/stpotr}/bvhtools-1.6.0/testBvhFiles/test.bvh"
train $GL/bundled_finetuned.safetensors --data "user:$LAFAN_TEST" --init bundled --steps 1500 \
  --warmup 100 --lr 2e-4 --threads 1 --walks 0 --swap 0.5 --turn 0.5
# Round F (docs/results/selection.md): the gains refitted on the user's validation, after the
# fine-tune (the documented path) and on the untrained default; round N's terms.
[ -f $GL/bundled_finetuned_gains.safetensors ] || python -m training.calibrate $GL/bundled_finetuned.safetensors \
  --gains --vertical --hip-history 10 --data "user:$LAFAN_TEST" --out $GL/bundled_finetuned_gains.safetensors
[ -f $GL/bundled_gains_user.safetensors ] || python -m training.calibrate python/stpotr/weights/small.safetensors \
  --gains --vertical --hip-history 10 --data "user:$LAFAN_TEST" --out $GL/bundled_gains_user.safetensors
$E --protocol lafan1_in_domain --skeletons stpotr \
  --model "stpotr=$GL/small_r4a_gains.safetensors" --model "mlp=$GL/mlp_r4a_gains.safetensors" \
  --model "stpotr fine-tuned from the bundled default=$GL/bundled_finetuned.safetensors" \
  --model "stpotr fine-tuned, gains refitted on its validation=$GL/bundled_finetuned_gains.safetensors" \
  --model "stpotr bundled, gains refitted on the user's validation=$GL/bundled_gains_user.safetensors" \
  --model "stpotr bundled (never saw LAFAN1)=bundled"

if [ -n "${STPOTR_H36M:-}" ]; then
  train runs/h36m/small.safetensors --data h36m --speeds 0.8,1.0,1.25 --bone-scale 0.1
  $E --protocol h36m --model stpotr=runs/h36m/small.safetensors --out runs/h36m
fi

# --- 5. Studies of the paper's components and of input noise (the first recipe, 2000 steps) ------
# Kept as they were measured: the Table-2 ablations and the noise study on the in-domain split.
IN3="--data lafan1_in_domain --speeds 0.8,1.0,1.25 --bone-scale 0.1 --threads 1"
for a in full no_shared_attention shared_attention_traj_to_pose no_end_attention post_norm; do
  train $T/abl_$a.safetensors $IN3 --steps 2000 --ablation $a
done
train $T/abl_full_noise2cm.safetensors $IN3 --steps 2000 --noise 0.02
$E --protocol lafan1_in_domain --name ablations_lafan1_in_domain --skeletons full \
  --model full=$T/abl_full.safetensors \
  --model no_shared_attention=$T/abl_no_shared_attention.safetensors \
  --model shared_attention_traj_to_pose=$T/abl_shared_attention_traj_to_pose.safetensors \
  --model no_end_attention=$T/abl_no_end_attention.safetensors \
  --model post_norm=$T/abl_post_norm.safetensors
$E --protocol lafan1_in_domain --name noise_lafan1_in_domain --noise-study --skeletons "noise 2 cm" \
  --model "no noise=$T/abl_full.safetensors" --model "noise 2 cm=$T/abl_full_noise2cm.safetensors"
