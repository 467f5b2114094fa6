# The complete calibration on the embedded PyBullet cell (simulated clock): every parameter, the
# lengths included. Three sets x one 1.1 m line x four rolls x 12 points, every point followed by
# 16 poses off the line on a 20 x 15 mm ring across the beam (48 poses on the line and 768 off it
# per set, 2448 in all): 5.3 h of robot time on the cell's clock (1.8 h a set), 19:00 to about
# 00:20. Analytic camera readings: rendered frames would take ~20 min of compute for these poses
# (0.5 s a pose at 1280x960); analytic ones finish in about four minutes on 2 cores, the night's
# fit of all three sets and the report included. Backlash, repeatability and vibration bursts stay on.
#
# The poses off the line are read in calibrated millimetres and give the fit the length scale a
# line lacks (docs/identification.md, "Lengths from poses off the line"); each roll's ring is
# fitted around where the beam really lands there (its nominal reading), so an arm whose beam
# lands mm off the screens' centres at some roll gets smaller offsets there, not rejected poses
# (the off_line_fit events say how each roll's pattern fitted). Planned with
#   linecal plan --cell default --points 12 --rolls 0,90,180,270 --offsets ring:20x15:16 \
#                --offset-points all --noise reading_scale_ppm=10 --sets 3
# which predicts the lengths to 0.03-0.3 mm (dd2, da1 the weakest on this box placement: its
# line barely turns J1), the joint zeros and twists to a few 0.001 deg, and says where the nominal
# readings may land: for an arm with the default priors' errors 4-12 mm (1σ) off the centres at
# rolls 90-270 (the campaign's branches flip the wrist at 180 and 270), which at 2σ shrinks a third
# of the ring and drops up to a quarter. This cell's errors are small: 72 of the 2304 offsets are
# shrunk (to 97 %); on two random cells of drivers/sim/random_cell.py 19 and 33 %, none dropped.
name: complete-sim
backend:
  kind: sim
  cell: ../cells/default.yaml
lines:
  - points: 12
    spacing_mm: -100
    rolls: [0, 90, 180, 270]
    off_line: {offsets: "ring:20x15:16", at_points: all}
sets: 3
policy: jacobian
threshold_px: 3
readings: analytic
window: {start: "19:00", end: "06:30"}
clock: simulated
start_time: "2026-12-14T18:55"
retries: {point: 2, nominal: 3}
suspenders: {max_gate_rejection: 0.5, pause_s: 60, max_pauses_per_point: 5, on_robot_fault: stop}
# identification.params omitted: every parameter is asked for; what the data cannot see (the base
# frame, dd6 along the beam, ...) is held and reported. The cameras' pixel -> mm maps come from a
# chrome-on-glass target certified to 10 ppm (the shipped printed chessboard is ~1000 ppm and puts
# ~1 mm into d4).
identification:
  method: constraint
  reading_scale_ppm: 10
output: ../../runs/complete-sim
