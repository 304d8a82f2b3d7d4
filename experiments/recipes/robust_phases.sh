# Shared by robust3d.sh and robust3d_ramp.sh (sourced, not run): the PPO goal3d base command of
# seed $SEED, the training phases that warm-start one another (robust3d.sh; robust3d_ramp.sh's are
# profile=robust3d's `phases`), and the two evaluation suites.
QUAD_MJ=${QUAD_MJ:-quad-mj}
BASE=(--quiet algo=ppo task=goal3d profile=fast3d seed="$SEED" train.stop_on_success=false)
phase() {   # phase DIR MINUTES overrides...: train DIR unless it finished, resuming a killed run
  local dir=$1 minutes=$2; shift 2
  [ -f "$dir/summary.json" ] && return 0
  local resume=false; [ -f "$dir/checkpoint.pt" ] && resume=true
  "$QUAD_MJ" train "${BASE[@]}" out="$dir" resume=$resume train.max_minutes="$minutes" "$@"
}
suites() {  # suites RUN: the held-out robustness suite and the nominal suite of RUN's best policy
  "$QUAD_MJ" eval checkpoint="$1" suite=robust out="$1/robust_suite"
  "$QUAD_MJ" eval checkpoint="$1" task=goal3d episodes=100 seed=777 out="$1/nominal_suite" record=false
}
