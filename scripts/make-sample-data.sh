#!/bin/sh
# Regenerates sample-data/campaign: a small SYNTHETIC campaign of overhead pool
# videos rendered by `tailbeat render` from model trajectories, with the truth
# they were made from kept beside them (truth/). Patterns follow the paper's
# three sweeps (bias, amplitude, frequency; two repetitions each) plus one
# forward-swimming transient from rest (Fig 11). A weak uniform water current
# is hidden in the physics (see truth/truth.ini) so that `tailbeat discover`
# has something to find, as the paper's own orbits drifted (Sec 3.1).
#
# usage: scripts/make-sample-data.sh BUILD/tailbeat OUTDIR
set -eu
TB=$1
OUT=$2
CURRENT_VX=0.0015   # m/s, pool frame (hidden effect)
CURRENT_VY=-0.0010
mkdir -p "$OUT/truth"
cat > "$OUT/truth/truth.ini" <<EOT
; SYNTHETIC campaign truth: what the videos were made from.
; Robot: sample-data/robot.ini (the paper's Table 1, Sec 3.2 coefficients), drag fixed, lift (20), body motion (13).
[effect]
name = current
vx = $CURRENT_VX
vy = $CURRENT_VY
[camera]
; tailbeat render defaults: 640x480, 30 fps, 1.75 m pool, tilt 3 deg, k1 -0.12, k2 0.02, noise 2, reflection, occlusions
EOT
echo "trial,bias_deg,amp_deg,freq_hz,source,phase_deg,t_start,calib,group,kind" > "$OUT/manifest.csv"
echo "trial,bias_deg,amp_deg,freq_hz,phase_deg,start_x_m,start_y_m,start_psi_rad,duration_s,render_seed,steady_radius_m,steady_period_s" > "$OUT/truth/trials.csv"

# Render the checkerboard clip (camera intrinsics and distortion).
"$TB" render --checkerboard -o "$OUT/checkerboard.mp4" --frames 40 --seed 7 2>/dev/null

num() { sed -n "s/.*\"$1\": \([-0-9.e+]*\).*/\1/p" | head -1; }

seed=10
trial() { # id bias amp freq phase rep
  id=$1; b=$2; a=$3; f=$4; ph=$5
  seed=$((seed + 1))
  if [ "$b" = 0 ]; then
    dur=30; sx=-0.40; sy=0.0; R=""; P=""
  else
    js=$("$TB" steady --bias-deg "$b" --amp-deg "$a" --freq-hz "$f" --json)
    R=$(echo "$js" | num radius_m); P=$(echo "$js" | num period_s)
    # One and a quarter turns after a 20 s start-up.
    dur=$(awk -v p="$P" 'BEGIN { printf "%.0f", 20 + 1.25 * p }')
    # Start so that the orbit centre is near the pool centre: clockwise turns
    # (positive bias) have their centre on the right (-y) of the start.
    sx=0.0; sy=$(awk -v r="$R" 'BEGIN { printf "%.3f", r * 0.9 }')
  fi
  "$TB" sim --bias-deg "$b" --amp-deg "$a" --freq-hz "$f" --phase-deg "$ph" --t-end "$dur" --dt 0.01 \
      --from "$sx,$sy,0,0,0,0" --current "$CURRENT_VX,$CURRENT_VY" -o "$OUT/truth/$id.sim.csv"
  "$TB" render "$OUT/truth/$id.sim.csv" -o "$OUT/$id.mp4" --truth "$OUT/truth/$id.render.csv" --seed "$seed" \
      --survey "$OUT/survey.csv" 2>/dev/null
  # Keep the truth small: the true path at 10 Hz and the render parameters.
  awk -F, '/^#/ { print; next } !h { print "t,x,y,psi"; h = 1; next } (NR % 10) == 0 { print $1 "," $2 "," $3 "," $4 }' \
      "$OUT/truth/$id.sim.csv" > "$OUT/truth/$id.csv"
  grep '^#' "$OUT/truth/$id.render.csv" > "$OUT/truth/$id.render.txt"
  rm -f "$OUT/truth/$id.sim.csv" "$OUT/truth/$id.render.csv"
  kind=turn; [ "$b" = 0 ] && kind=forward
  echo "$id,$b,$a,$f,$id.mp4,$ph,0,calib.ini,,$kind" >> "$OUT/manifest.csv"
  echo "$id,$b,$a,$f,$ph,$sx,$sy,0,$dur,$seed,$R,$P" >> "$OUT/truth/trials.csv"
}

# Bias sweep (15 deg, 0.9 Hz), amplitude sweep (bias 20, 0.9 Hz), frequency sweep (bias 20, 15 deg).
for b in 20 30 40; do trial "b${b}_r1" "$b" 15 0.9 0; trial "b${b}_r2" "$b" 15 0.9 90; done
for a in 10 25; do trial "a${a}_r1" 20 "$a" 0.9 0; trial "a${a}_r2" 20 "$a" 0.9 180; done
for f in 0.7 1.2; do trial "f${f}_r1" 20 15 "$f" 0; trial "f${f}_r2" 20 15 "$f" 270; done
trial fwd_r1 0 15 0.9 0

# Calibration: camera from the checkerboard, pool from the eight surveyed marks
# around the rim (the renderer's survey; the camera is tilted, so a homography).
"$TB" calib --checkerboard "$OUT/checkerboard.mp4" --points "$OUT/survey.csv" --video "$OUT/b20_r1.mp4" \
    -o "$OUT/calib.ini" 2>"$OUT/truth/calib-report.txt"
echo "sample campaign written to $OUT ($(du -sh "$OUT" | cut -f1))"
